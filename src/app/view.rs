//! The editor's camera: which canvas point sits at the centre of the canvas area and how many
//! screen pixels one canvas unit spans.
//!
//! Everything is kept relative to the centre (as [`View`] does), so a view at zoom 10^12 keeps
//! full f64 precision: a pan moves the centre by `pixels / zoom`, a zoom about the cursor moves
//! it so that the canvas point under the cursor stays under the cursor. The zoom is limited to
//! what the engine accepts for a stroke ([`MIN_ZOOM`]..=[`MAX_ZOOM`]); a zoom past that is
//! refused with an error the status bar shows, and the camera stays where it was.

use glam::DVec2;

use crate::stroke::{MAX_ZOOM, MIN_ZOOM, View};

/// Why the camera refused to move.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("zoom {0:.3e} is beyond the deepest zoom the engine paints at ({max:.0e})", max = MAX_ZOOM)]
    TooDeep(f64),
    #[error("zoom {0:.3e} is below the smallest zoom the engine paints at ({min:.0e})", min = MIN_ZOOM)]
    TooFar(f64),
}

/// The camera: centre (canvas units) and zoom (screen pixels per canvas unit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub center: DVec2,
    pub zoom: f64,
}

/// A size of the canvas area in screen pixels, whole and at least 1 on each side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Viewport {
    pub width: u32,
    pub height: u32,
}

impl Viewport {
    /// The viewport of a `width x height` pixel area (fractions rounded, at least 1 pixel).
    pub fn of(width: f64, height: f64) -> Viewport {
        let side = |v: f64| {
            if v.is_finite() {
                v.round().clamp(1.0, 65536.0) as u32
            } else {
                1
            }
        };
        Viewport {
            width: side(width),
            height: side(height),
        }
    }

    pub fn size(self) -> DVec2 {
        DVec2::new(self.width as f64, self.height as f64)
    }
}

impl Camera {
    /// The camera that shows a whole `canvas` (size in canvas units) in `viewport` with a margin.
    pub fn fit(canvas: DVec2, viewport: Viewport) -> Camera {
        let margin = 0.92;
        let fit = (viewport.size() / canvas).min_element() * margin;
        Camera {
            center: canvas * 0.5,
            zoom: fit.clamp(MIN_ZOOM, MAX_ZOOM),
        }
    }

    /// The stroke view this camera gives in `viewport`.
    pub fn view(&self, viewport: Viewport) -> View {
        View {
            center: self.center,
            zoom: self.zoom,
            width: viewport.width,
            height: viewport.height,
        }
    }

    /// Moves the picture by `delta` screen pixels (a drag to the right shows what was left).
    pub fn pan(&mut self, delta: DVec2) {
        let moved = self.center - delta / self.zoom;
        if moved.is_finite() {
            self.center = moved;
        }
    }

    /// Multiplies the zoom by `factor`, keeping the canvas point under `cursor` (screen pixels
    /// in `viewport`) where it is. Refused, with the camera unchanged, beyond the engine's range.
    pub fn zoom_about(
        &mut self,
        cursor: DVec2,
        factor: f64,
        viewport: Viewport,
    ) -> Result<(), CameraError> {
        let zoom = self.zoom * factor;
        if zoom.is_nan() || zoom > MAX_ZOOM {
            return Err(CameraError::TooDeep(zoom));
        }
        if zoom < MIN_ZOOM {
            return Err(CameraError::TooFar(zoom));
        }
        let view = self.view(viewport);
        let anchor = view.to_canvas(cursor);
        // After the zoom `anchor` must map to `cursor` again.
        let offset = cursor - viewport.size() * 0.5;
        self.center = anchor - offset / zoom;
        self.zoom = zoom;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VP: Viewport = Viewport {
        width: 800,
        height: 600,
    };

    #[test]
    fn fit_centres_the_canvas_inside_the_viewport() {
        let c = Camera::fit(DVec2::new(1000.0, 500.0), VP);
        assert_eq!(c.center, DVec2::new(500.0, 250.0));
        assert!((c.zoom - 0.8 * 0.92).abs() < 1e-12);
        let v = c.view(VP);
        let corner = v.to_screen(DVec2::ZERO);
        assert!(corner.x > 0.0 && corner.y > 0.0);
        let far = v.to_screen(DVec2::new(1000.0, 500.0));
        assert!(far.x < 800.0 && far.y < 600.0);
    }

    #[test]
    fn zoom_keeps_the_point_under_the_cursor() {
        let mut c = Camera::fit(DVec2::new(1000.0, 1000.0), VP);
        let cursor = DVec2::new(123.0, 456.0);
        let before = c.view(VP).to_canvas(cursor);
        for _ in 0..40 {
            c.zoom_about(cursor, 2.0, VP).unwrap();
        }
        assert!(c.zoom > 1e11);
        let after = c.view(VP).to_canvas(cursor);
        assert!((after - before).length() < 1e-9, "{before} {after}");
        // A pixel next to the cursor is one pixel of canvas away, at full precision.
        let next = c.view(VP).to_canvas(cursor + DVec2::X);
        assert!(((next.x - after.x) * c.zoom - 1.0).abs() < 1e-3);
    }

    #[test]
    fn zoom_past_the_engine_is_refused_and_changes_nothing() {
        let mut c = Camera {
            center: DVec2::new(10.0, 10.0),
            zoom: 1e12,
        };
        let before = c;
        let err = c.zoom_about(DVec2::new(5.0, 5.0), 100.0, VP).unwrap_err();
        assert_eq!(err, CameraError::TooDeep(1e14));
        assert_eq!(c, before);
        c.zoom = 1e-8;
        assert!(matches!(
            c.zoom_about(DVec2::ZERO, 0.01, VP),
            Err(CameraError::TooFar(_))
        ));
        assert!(c.zoom_about(DVec2::ZERO, f64::NAN, VP).is_err());
    }

    #[test]
    fn pan_moves_the_picture_with_the_pointer() {
        let mut c = Camera {
            center: DVec2::new(100.0, 100.0),
            zoom: 2.0,
        };
        let p = DVec2::new(120.0, 80.0);
        let s = c.view(VP).to_screen(p);
        c.pan(DVec2::new(10.0, -4.0));
        let s2 = c.view(VP).to_screen(p);
        assert_eq!(s2 - s, DVec2::new(10.0, -4.0));
        c.pan(DVec2::new(f64::NAN, 0.0));
        assert!(c.center.is_finite());
    }

    #[test]
    fn viewport_sizes_are_whole_and_positive() {
        assert_eq!(
            Viewport::of(0.2, 10.6),
            Viewport {
                width: 1,
                height: 11
            }
        );
        assert_eq!(Viewport::of(f64::NAN, 1e9).width, 1);
        assert_eq!(Viewport::of(f64::NAN, 1e9).height, 65536);
    }
}
