//! Colour arcs (paper 3.3), keyed by the boundary edge each arc starts at.
//!
//! Around a point, its incident boundary edges cut the full turn into sectors. The paper stores
//! each arc as (start direction, end direction, colour) with the rule that arcs are disjoint, cover
//! 2 pi and start and end on boundary edges. We store the same information without angles: one
//! colour per incident boundary edge, for the sector that starts at that edge and turns
//! counter-clockwise (in (x, y) coordinates) to the next boundary edge. A point with no incident
//! boundary has a single arc covering everything (key `None`).
//!
//! Keying by edge makes the three conditions hold by construction and stays exact at any zoom,
//! where an angle near a boundary direction could not be told apart from it in f64. When a
//! boundary edge `a-b` is split at a new point `x`, the arc keyed `b` at `a` becomes keyed `x`;
//! compositing recomputes the arcs of every point whose boundary edges changed.
//!
//! ```text
//!            b                 arcs of p:
//!            |  sector keyed b  (b -> ccw -> c)  colour 1
//!     c -----p                  (c -> ccw -> d)  colour 2
//!             \                 (d -> ccw -> b)  colour 3
//!              d
//! ```

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::color::Rgba;

/// The colour arcs of one point: `(key, colour)` pairs, at most one per key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode)]
pub struct ColorArcs(pub Vec<(Option<u32>, Rgba)>);

impl ColorArcs {
    /// One arc covering the full turn.
    pub fn single(color: Rgba) -> ColorArcs {
        ColorArcs(vec![(None, color)])
    }

    /// The colour of the sector keyed `key`. A missing key cannot happen in a checked canvas;
    /// it resolves to transparent rather than panicking.
    pub fn color(&self, key: Option<u32>) -> Rgba {
        self.0
            .iter()
            .find(|(k, _)| *k == key)
            .map(|&(_, c)| c)
            .unwrap_or(Rgba::TRANSPARENT)
    }

    /// The keys, i.e. the neighbours across this point's boundary edges.
    pub fn keys(&self) -> impl Iterator<Item = Option<u32>> + '_ {
        self.0.iter().map(|(k, _)| *k)
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The paper's rule: the arc whose sector contains the direction `d` from `p` starts at the
/// boundary edge nearest clockwise of it. `None` if the direction lies exactly
/// along a boundary edge. Angles are compared with cross products, not `atan2`, so sectors a few
/// ulps wide at extreme zoom are still told apart.
pub(crate) fn arc_key_towards(
    p: DVec2,
    d: DVec2,
    boundaries: impl Iterator<Item = (u32, DVec2)>,
) -> Option<Option<u32>> {
    // Half-turn index of `e` measured clockwise from `d`: 0 within (0, pi), 1 at pi, 2 beyond.
    let half = |e: DVec2| {
        let s = d.perp_dot(e);
        if s < 0.0 {
            0
        } else if s == 0.0 {
            1
        } else {
            2
        }
    };
    let mut best: Option<(DVec2, u32)> = None;
    for (b, q) in boundaries {
        let e = q - p;
        if d.perp_dot(e) == 0.0 && d.dot(e) > 0.0 {
            return None;
        }
        let better = match best {
            None => true,
            Some((cur, _)) => {
                let (h, hc) = (half(e), half(cur));
                h < hc || (h == hc && e.perp_dot(cur) < 0.0)
            }
        };
        if better {
            best = Some((e, b));
        }
    }
    Some(best.map(|(_, b)| b))
}
