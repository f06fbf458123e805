//! Property test: hundreds of random hard and soft, opaque and translucent, overlapping strokes
//! at zooms from 1 to 10^12; every invariant is checked after every stroke.
//!
//! Seeded so failures reproduce. `PROPTEST_CASES=N` runs more paintings.

use glam::DVec2;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::stroke::{Brush, BrushKind, Sample, Stroke, View};

/// A few anchors, so strokes at deep zoom land on each other and on older geometry.
const ANCHORS: [(f64, f64); 3] = [(500.0, 500.0), (250.0, 730.0), (0.0, 1000.0)];

fn stroke_strategy() -> impl Strategy<Value = Stroke> {
    (
        0usize..ANCHORS.len(),
        prop_oneof![3 => Just(0i32), 1 => 1i32..=12], // zoom exponent: mostly 1, some deep
        (-420.0f64..420.0, -420.0f64..420.0),
        prop::collection::vec((-120.0f64..120.0, -120.0f64..120.0, 0.2f64..1.0), 1..10),
        2.0f64..40.0,
        prop_oneof![Just(None), (0.0f64..0.95).prop_map(Some)],
        (
            0.0f32..1.0,
            0.0f32..1.0,
            0.0f32..1.0,
            prop_oneof![Just(1.0f32), 0.1f32..1.0],
        ),
    )
        .prop_map(
            |(anchor, exp, (ox, oy), pts, radius, hardness, (r, g, b, a))| {
                let zoom = 10f64.powi(exp);
                let (ax, ay) = ANCHORS[anchor];
                // Zoomed views sit on the anchor; at zoom 1 the view wanders over the canvas.
                let center = if exp == 0 {
                    DVec2::new(500.0 + ox, 500.0 + oy)
                } else {
                    DVec2::new(ax, ay)
                };
                let samples = pts
                    .iter()
                    .map(|&(x, y, p)| {
                        Sample::with_pressure(center.x + x / zoom, center.y + y / zoom, p)
                    })
                    .collect();
                let kind = match hardness {
                    None => BrushKind::Hard,
                    Some(h) => BrushKind::Soft { hardness: h },
                };
                Stroke {
                    brush: Brush {
                        kind,
                        radius,
                        color: Rgba::new(r, g, b, a),
                    },
                    view: View {
                        center,
                        zoom,
                        width: 800,
                        height: 800,
                    },
                    samples,
                }
            },
        )
}

proptest! {
    #![proptest_config(Config {
        cases: 2,
        rng_seed: RngSeed::Fixed(0x5EED_7419),
        failure_persistence: None,
        max_shrink_iters: 64,
        ..Config::default()
    })]

    #[test]
    fn every_invariant_holds_after_every_stroke(strokes in prop::collection::vec(stroke_strategy(), 200..=220)) {
        let mut canvas = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap();
        for (i, s) in strokes.iter().enumerate() {
            let next = canvas.paint(s).map_err(|e| TestCaseError::fail(format!("stroke {i}: {e}")))?;
            next.check().map_err(|e| TestCaseError::fail(format!("after stroke {i}: {e}\n{s:?}")))?;
            canvas = next;
        }
        prop_assert!(canvas.stats().points > 1000);
    }
}
