//! The scale each point was painted at: what simplification may move a boundary by.
//!
//! A stroke's points (its contour points, the points its falloff refinement adds and the
//! intersection points it makes) take consecutive ids from its parent's next point id on, so
//! one entry per stroke holds the scale of all of them: the first id of the run and the size of
//! a screen pixel, in canvas units, of the view the stroke was painted through (`1 / zoom`). A
//! point's scale is the entry with the largest first id at or below its own.
//!
//! Nothing here is stored in the file: every snapshot that a stroke made names its stroke in
//! the history, so loading gives each snapshot its entry again ([`crate::history::History`]
//! does it as it takes each snapshot in). Points whose scale is not known (the blank canvas's
//! border, a snapshot stored whole without the strokes before it) are never moved.

use imbl::OrdMap;

use super::PointId;

/// First point id of each stroke's run -> the canvas size of one screen pixel there.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PaintedScales(OrdMap<PointId, f64>);

impl PaintedScales {
    /// The size of a screen pixel, in canvas units, of the view that painted point `id`.
    pub fn pixel_of(&self, id: PointId) -> Option<f64> {
        self.0.get_prev(&id).map(|(_, &px)| px)
    }

    /// Records that the points `first..` (up to the next entry) were painted with pixels of
    /// `pixel` canvas units. A pixel that is not finite and positive is not recorded (its points
    /// stay unmoved).
    pub fn record(&mut self, first: PointId, pixel: f64) {
        if pixel.is_finite() && pixel > 0.0 && self.0.get(&first) != Some(&pixel) {
            self.0.insert(first, pixel);
        }
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_takes_the_scale_of_the_run_it_is_in() {
        let mut s = PaintedScales::default();
        assert_eq!(s.pixel_of(PointId(3)), None);
        s.record(PointId(8), 1.0);
        s.record(PointId(20), 1e-9);
        s.record(PointId(30), f64::NAN);
        assert_eq!(s.pixel_of(PointId(7)), None);
        assert_eq!(s.pixel_of(PointId(8)), Some(1.0));
        assert_eq!(s.pixel_of(PointId(19)), Some(1.0));
        assert_eq!(s.pixel_of(PointId(20)), Some(1e-9));
        assert_eq!(s.pixel_of(PointId(1000)), Some(1e-9));
        assert_eq!(s.len(), 2);
    }
}
