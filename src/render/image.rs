//! A straight-alpha RGBA8 image and its PNG I/O.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

/// Why an image could not be written or read. Each message is one line naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("cannot write PNG to {}: {err}", path.display())]
    WritePng { path: PathBuf, err: String },
    #[error("cannot read PNG from {}: {err}", path.display())]
    ReadPng { path: PathBuf, err: String },
}

/// A row-major image of straight (non-premultiplied) RGBA8 pixels, origin top-left.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 4]>,
}

impl Image {
    /// A fully transparent image.
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            pixels: vec![[0; 4]; width as usize * height as usize],
        }
    }

    /// The pixel at column `x`, row `y`. Panics outside the image.
    pub fn get(&self, x: u32, y: u32) -> [u8; 4] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside {}x{}",
            self.width,
            self.height
        );
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Sets the pixel at column `x`, row `y`. Panics outside the image.
    pub fn set(&mut self, x: u32, y: u32, px: [u8; 4]) {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside {}x{}",
            self.width,
            self.height
        );
        self.pixels[y as usize * self.width as usize + x as usize] = px;
    }

    /// Row `y` as a slice of pixels.
    pub fn row(&self, y: u32) -> &[[u8; 4]] {
        let w = self.width as usize;
        &self.pixels[y as usize * w..(y as usize + 1) * w]
    }

    /// Writes an 8-bit RGBA PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let fail = |err: String| RenderError::WritePng {
            path: path.to_path_buf(),
            err,
        };
        let file = File::create(path).map_err(|e| fail(e.to_string()))?;
        let mut out = BufWriter::new(file);
        self.encode_png(&mut out).map_err(fail)?;
        out.flush().map_err(|e| fail(e.to_string()))
    }

    /// The image as an 8-bit RGBA PNG stream into `out`.
    pub fn encode_png(&self, out: impl Write) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image is {}x{}, PNG needs at least 1x1",
                self.width, self.height
            ));
        }
        let mut encoder = png::Encoder::new(out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer
            .write_image_data(self.pixels.as_flattened())
            .map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())
    }

    /// Reads any PNG (grey, grey+alpha, RGB, RGBA, palette, 1 to 16 bits) as straight RGBA8.
    pub fn read_png(path: &Path) -> Result<Image, RenderError> {
        let fail = |err: String| RenderError::ReadPng {
            path: path.to_path_buf(),
            err,
        };
        let file = File::open(path).map_err(|e| fail(e.to_string()))?;
        Image::decode_png(BufReader::new(file)).map_err(fail)
    }

    /// [`Image::read_png`] of a PNG stream (a file, or bytes in memory through a `Cursor`).
    pub fn decode_png(input: impl BufRead + Seek) -> Result<Image, String> {
        let mut decoder = png::Decoder::new(input);
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| "image too large".to_string())?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(format!("unsupported bit depth {:?}", info.bit_depth));
        }
        let (width, height) = (info.width, info.height);
        let n = width as usize * height as usize;
        let data = &buf[..info.buffer_size()];
        let line = info.line_size;
        let channels = match info.color_type {
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Indexed => return Err("palette was not expanded".into()),
        };
        let mut pixels = Vec::with_capacity(n);
        for y in 0..height as usize {
            let row = &data[y * line..y * line + width as usize * channels];
            for px in row.chunks_exact(channels) {
                pixels.push(match *px {
                    [g] => [g, g, g, 255],
                    [g, a] => [g, g, g, a],
                    [r, g, b] => [r, g, b, 255],
                    [r, g, b, a] => [r, g, b, a],
                    _ => unreachable!(),
                });
            }
        }
        Ok(Image {
            width,
            height,
            pixels,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_is_exact() {
        let mut img = Image::new(7, 5);
        for y in 0..5 {
            for x in 0..7 {
                img.set(
                    x,
                    y,
                    [
                        (x * 37) as u8,
                        (y * 51) as u8,
                        (x * y * 13) as u8,
                        (x * 40 + y) as u8,
                    ],
                );
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("round_trip.png");
        img.write_png(&path).unwrap();
        let back = Image::read_png(&path).unwrap();
        assert_eq!(back, img);
    }

    #[test]
    fn png_errors_name_the_file() {
        let img = Image::new(2, 2);
        let err = img
            .write_png(Path::new("/nonexistent-dir-tripaint/x.png"))
            .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("cannot write PNG to /nonexistent-dir-tripaint/x.png: "),
            "{msg}"
        );
        assert!(!msg.contains('\n'));
        let err = Image::read_png(Path::new("/nonexistent-dir-tripaint/x.png")).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("cannot read PNG from /nonexistent-dir-tripaint/x.png: ")
        );
    }
}
