//! Layout of the undo tree for the history panel: each snapshot gets a row (its depth, the
//! number of strokes from the blank canvas) and a lane (a column per branch).
//!
//! A depth-first walk from the root gives a node's first child its parent's lane and every
//! further child a new lane to the right, so the main line of a painting is one straight column
//! and each branch starts beside the snapshot it grew from. The walk is iterative (a history has
//! thousands of snapshots) and O(n).

use crate::history::{History, SnapshotId};

/// Where one snapshot sits in the tree drawing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Place {
    pub depth: u32,
    pub lane: u32,
}

/// The tree's layout, indexed by snapshot id.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TreeLayout {
    pub places: Vec<Place>,
    pub lanes: u32,
    pub depth: u32,
}

impl TreeLayout {
    pub fn of(history: &History) -> TreeLayout {
        let n = history.len();
        let mut places = vec![Place { depth: 0, lane: 0 }; n];
        let mut lanes = 1;
        let mut depth = 0;
        let mut stack: Vec<SnapshotId> = vec![0];
        while let Some(id) = stack.pop() {
            let here = places[id as usize];
            depth = depth.max(here.depth);
            let Ok(node) = history.node(id) else { continue };
            // Pushed in reverse so that the first child is walked first and keeps the lane.
            for (k, &child) in node.children.iter().enumerate().rev() {
                let lane = if k == 0 {
                    here.lane
                } else {
                    lanes += 1;
                    lanes - 1
                };
                places[child as usize] = Place {
                    depth: here.depth + 1,
                    lane,
                };
                stack.push(child);
            }
        }
        TreeLayout {
            places,
            lanes,
            depth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canvas::Canvas;
    use crate::color::Rgba;

    #[test]
    fn branches_get_their_own_lanes() {
        let blank = Canvas::blank(10.0, 10.0, Rgba::WHITE).unwrap();
        let mut h = History::new(blank.clone());
        h.push(blank.clone(), None); // 1
        h.push(blank.clone(), None); // 2
        h.jump(1).unwrap();
        h.push(blank.clone(), None); // 3: a branch from 1
        h.jump(0).unwrap();
        h.push(blank.clone(), None); // 4: a branch from the root
        let t = TreeLayout::of(&h);
        assert_eq!(t.places[0], Place { depth: 0, lane: 0 });
        assert_eq!(t.places[1], Place { depth: 1, lane: 0 });
        assert_eq!(t.places[2], Place { depth: 2, lane: 0 });
        assert_eq!(t.places[3].depth, 2);
        assert_eq!(t.places[4].depth, 1);
        assert_ne!(t.places[3].lane, 0);
        assert_ne!(t.places[4].lane, 0);
        assert_ne!(t.places[3].lane, t.places[4].lane);
        assert_eq!((t.lanes, t.depth), (3, 2));
    }

    #[test]
    fn a_long_line_is_one_lane() {
        let blank = Canvas::blank(10.0, 10.0, Rgba::WHITE).unwrap();
        let mut h = History::new(blank.clone());
        for _ in 0..5000 {
            h.push(blank.clone(), None);
        }
        let t = TreeLayout::of(&h);
        assert_eq!((t.lanes, t.depth), (1, 5000));
        assert_eq!(
            t.places[5000],
            Place {
                depth: 5000,
                lane: 0
            }
        );
    }
}
