//! Tools and brush settings, and the stroke a gesture makes with them.
//!
//! A gesture is recorded as screen-pixel samples of the view it was painted through; when it
//! ends, [`Gesture::stroke`] turns them into a [`Stroke`] in canvas units with that view, so the
//! engine vectorizes exactly what the artist saw (brush sizes are screen pixels of the view).
//! The eraser is a brush that paints the canvas background back with the brush's shape.

use glam::DVec2;

use crate::color::Rgba;
use crate::stroke::{Brush, BrushKind, MAX_RADIUS_PX, Sample, Stroke, View};

/// What a drag on the canvas does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tool {
    /// Hard round brush (B).
    Brush,
    /// Airbrush: opaque core, linear falloff (A).
    SoftBrush,
    /// Paints the background colour back (E).
    Eraser,
    /// Picks the mesh colour under the cursor (I, or Alt-click with any tool).
    Eyedropper,
}

impl Tool {
    pub const ALL: [Tool; 4] = [Tool::Brush, Tool::SoftBrush, Tool::Eraser, Tool::Eyedropper];

    pub fn label(self) -> &'static str {
        match self {
            Tool::Brush => "Brush (B)",
            Tool::SoftBrush => "Soft brush (A)",
            Tool::Eraser => "Eraser (E)",
            Tool::Eyedropper => "Eyedropper (I)",
        }
    }
}

/// Smallest and largest brush radius the size slider offers, in screen pixels.
pub const MIN_SIZE_PX: f64 = 0.5;
pub const MAX_SIZE_PX: f64 = 2000.0;
/// How many recent colours the palette row keeps.
pub const RECENT_COLORS: usize = 12;

/// The settings a stroke is painted with.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolSettings {
    pub tool: Tool,
    /// Brush radius in screen pixels.
    pub size: f64,
    /// Fraction of the radius that is fully opaque (soft brush and soft eraser).
    pub hardness: f64,
    /// Multiplies the colour's alpha.
    pub opacity: f64,
    /// Straight-alpha brush colour.
    pub color: Rgba,
    /// Recently painted colours, newest first, without repeats.
    pub recent: Vec<Rgba>,
}

impl Default for ToolSettings {
    fn default() -> Self {
        ToolSettings {
            tool: Tool::Brush,
            size: 12.0,
            hardness: 0.3,
            opacity: 1.0,
            color: Rgba::new(0.1, 0.1, 0.12, 1.0),
            recent: Vec::new(),
        }
    }
}

impl ToolSettings {
    /// `]` makes the brush larger, `[` smaller, by a fixed ratio per press.
    pub fn grow(&mut self, steps: i32) {
        self.size = (self.size * 1.25f64.powi(steps)).clamp(MIN_SIZE_PX, MAX_SIZE_PX);
    }

    /// The brush a painting tool paints with on a canvas of `background`; `None` for the
    /// eyedropper, which does not paint.
    pub fn brush(&self, background: Rgba) -> Option<Brush> {
        // A setting that is not a number falls back to its default rather than reaching the
        // engine (clamp keeps NaN).
        let or = |v: f64, default: f64| if v.is_finite() { v } else { default };
        let defaults = ToolSettings::default();
        let soft = BrushKind::Soft {
            hardness: or(self.hardness, defaults.hardness).clamp(0.0, 1.0),
        };
        let (kind, base) = match self.tool {
            Tool::Brush => (BrushKind::Hard, self.color),
            Tool::SoftBrush => (soft, self.color),
            Tool::Eraser => (
                BrushKind::Hard,
                Rgba([background.0[0], background.0[1], background.0[2], 1.0]),
            ),
            Tool::Eyedropper => return None,
        };
        let [r, g, b, a] = base.0;
        let alpha = (a as f64 * or(self.opacity, 1.0).clamp(0.0, 1.0)) as f32;
        Some(Brush {
            kind,
            radius: or(self.size, defaults.size).clamp(MIN_SIZE_PX, MAX_RADIUS_PX),
            color: Rgba([r, g, b, alpha]),
        })
    }

    /// Remembers `color` at the front of the recent row.
    pub fn remember(&mut self, color: Rgba) {
        self.recent.retain(|&c| c != color);
        self.recent.insert(0, color);
        self.recent.truncate(RECENT_COLORS);
    }
}

/// A drag in progress: the samples in screen pixels of one view.
#[derive(Clone, Debug, PartialEq)]
pub struct Gesture {
    pub brush: Brush,
    pub view: View,
    /// Screen positions (pixels of `view`) with pen pressure in `[0, 1]`.
    pub points: Vec<(DVec2, f64)>,
}

/// Samples closer than this many screen pixels to the previous one are skipped: they add
/// nothing the vectorizer can see and would only slow the commit.
const MIN_SAMPLE_SPACING_PX: f64 = 0.75;

impl Gesture {
    pub fn new(brush: Brush, view: View) -> Gesture {
        Gesture {
            brush,
            view,
            points: Vec::new(),
        }
    }

    /// Adds a pointer sample; non-finite positions (a pointer that left the window) are ignored.
    pub fn push(&mut self, screen: DVec2, pressure: f64) {
        if !screen.is_finite() {
            return;
        }
        let pressure = if pressure.is_finite() {
            pressure.clamp(0.0, 1.0)
        } else {
            1.0
        };
        if let Some(&(last, _)) = self.points.last()
            && (screen - last).length() < MIN_SAMPLE_SPACING_PX
        {
            return;
        }
        self.points.push((screen, pressure));
    }

    /// The stroke in canvas units; `None` if no sample was recorded.
    pub fn stroke(&self) -> Option<Stroke> {
        if self.points.is_empty() {
            return None;
        }
        let samples = self
            .points
            .iter()
            .map(|&(s, pressure)| {
                let p = self.view.to_canvas(s);
                Sample::with_pressure(p.x, p.y, pressure)
            })
            .collect();
        Some(Stroke {
            brush: self.brush,
            view: self.view,
            samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view() -> View {
        View {
            center: DVec2::new(50.0, 50.0),
            zoom: 4.0,
            width: 400,
            height: 200,
        }
    }

    #[test]
    fn a_gesture_becomes_a_stroke_in_canvas_units() {
        let s = ToolSettings::default();
        let mut g = Gesture::new(s.brush(Rgba::WHITE).unwrap(), view());
        g.push(DVec2::new(200.0, 100.0), 1.0);
        g.push(DVec2::new(200.2, 100.0), 1.0); // too close: skipped
        g.push(DVec2::new(240.0, 100.0), 0.5);
        g.push(DVec2::new(f64::NAN, 3.0), 1.0);
        let stroke = g.stroke().unwrap();
        assert_eq!(stroke.samples.len(), 2);
        assert_eq!(stroke.samples[0].pos, DVec2::new(50.0, 50.0));
        assert_eq!(stroke.samples[1].pos, DVec2::new(60.0, 50.0));
        assert_eq!(stroke.samples[1].pressure, 0.5);
        stroke.validate().unwrap();
        assert!(Gesture::new(stroke.brush, view()).stroke().is_none());
    }

    #[test]
    fn the_eraser_paints_the_opaque_background() {
        let s = ToolSettings {
            tool: Tool::Eraser,
            opacity: 0.5,
            ..ToolSettings::default()
        };
        let b = s.brush(Rgba::new(0.2, 0.4, 0.6, 1.0)).unwrap();
        assert_eq!(b.color, Rgba::new(0.2, 0.4, 0.6, 0.5));
        assert_eq!(b.kind, BrushKind::Hard);
        let pick = ToolSettings {
            tool: Tool::Eyedropper,
            ..ToolSettings::default()
        };
        assert!(pick.brush(Rgba::WHITE).is_none());
    }

    #[test]
    fn size_steps_stay_in_range_and_recent_colours_do_not_repeat() {
        let mut s = ToolSettings::default();
        s.grow(100);
        assert_eq!(s.size, MAX_SIZE_PX);
        s.grow(-1000);
        assert_eq!(s.size, MIN_SIZE_PX);
        for i in 0..20 {
            s.remember(Rgba::new(i as f32 / 20.0, 0.0, 0.0, 1.0));
        }
        s.remember(Rgba::new(0.5, 0.0, 0.0, 1.0));
        assert_eq!(s.recent.len(), RECENT_COLORS);
        assert_eq!(s.recent[0], Rgba::new(0.5, 0.0, 0.0, 1.0));
        assert_eq!(s.recent.iter().filter(|c| c.0[0] == 0.5).count(), 1);
    }
}
