//! Property test over random strokes (seeded: a failure reproduces, and becomes a plain
//! regression test in `tests.rs`).

use glam::DVec2;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

use super::tests::{CANVAS, check_geometry, stroke};
use super::*;
use crate::stroke::{BrushKind, Sample, View};

#[derive(Clone, Debug)]
struct Case {
    n: usize,
    radius: f64,
    hardness: Option<f64>,
    log_zoom: f64,
    anchor_mode: u8,
    anchor: (f64, f64),
    steps: Vec<(f64, f64, f64)>,
    view_offset: (f64, f64),
    pressure: bool,
}

fn case() -> impl Strategy<Value = Case> {
    (
        1usize..=40,
        1.0f64..40.0,
        // Thin ramps (inner and outer contours a pixel or two apart) are where pruning one level
        // could touch the other: a third of the cases.
        prop_oneof![
            Just(None),
            (0.0f64..=1.0).prop_map(Some),
            (0.85f64..1.0).prop_map(Some)
        ],
        0.0f64..12.0,
        0u8..6,
        (0.0f64..1.0, 0.0f64..1.0),
        proptest::collection::vec((-1.5f64..1.5, -1.5f64..1.5, 0.0f64..1.0), 40),
        (-500.0f64..500.0, -500.0f64..500.0),
        any::<bool>(),
    )
        .prop_map(
            |(n, radius, hardness, log_zoom, anchor_mode, anchor, steps, view_offset, pressure)| {
                Case {
                    n,
                    radius,
                    hardness,
                    log_zoom,
                    anchor_mode,
                    anchor,
                    steps,
                    view_offset,
                    pressure,
                }
            },
        )
}

/// The stroke of a case: a random walk of `n` samples in steps of up to 1.5 radii (so it tangles,
/// leaving holes and gaps narrower than a pixel) at the case's zoom,
/// starting inside the canvas, on a border line or at a corner (so partly outside), with a
/// smoothly varying pressure when `pressure` is set.
fn build(c: &Case) -> Stroke {
    let z = 10f64.powf(c.log_zoom);
    let (u, v) = c.anchor;
    let near = |t: f64, edge: f64| edge + (t - 0.5) * 20.0 / z;
    let anchor = match c.anchor_mode {
        0 | 1 => DVec2::new(u * 1000.0, v * 1000.0),
        2 => DVec2::new(near(u, 0.0), v * 1000.0),
        3 => DVec2::new(near(u, 1000.0), v * 1000.0),
        4 => DVec2::new(u * 1000.0, near(v, if u < 0.5 { 0.0 } else { 1000.0 })),
        _ => DVec2::new(
            near(u, if v < 0.5 { 0.0 } else { 1000.0 }),
            near(v, if u < 0.5 { 0.0 } else { 1000.0 }),
        ),
    };
    let kind = c
        .hardness
        .map_or(BrushKind::Hard, |hardness| BrushKind::Soft { hardness });
    let view = View {
        center: anchor + DVec2::new(c.view_offset.0, c.view_offset.1) / z,
        zoom: z,
        width: 800,
        height: 601,
    };
    let mut s = stroke(kind, c.radius, view, &[]);
    let mut p = anchor;
    let mut pressure: f64 = 1.0;
    for k in 0..c.n {
        let (dx, dy, w) = c.steps[k];
        if k > 0 {
            let step = DVec2::new(dx, dy) * c.radius;
            p += step / z;
            if c.pressure {
                // |d radius / d arc length| <= 1/4.
                let dp = (w - 0.5) * (0.5 * step.length() / c.radius).min(1.0);
                pressure = (pressure + dp).clamp(0.2, 1.0);
            }
        }
        s.samples.push(Sample { pos: p, pressure });
    }
    s
}

/// Every vertex off the border lies near its level's contour of the exact brush model.
fn check_on_contour(s: &Stroke, c: &Contours) -> Result<(), String> {
    let z = s.view.zoom;
    let h = c.grid_step * z;
    for l in &c.contours {
        let fraction = match (l.level, c.shape) {
            (Level::Inner, Shape::Soft { inner_fraction }) => inner_fraction,
            (Level::Inner, Shape::Hard) => return Err("inner loop in a hard shape".into()),
            (Level::Outer, _) => 1.0,
        };
        for p in &l.points {
            let on_border = p.x == 0.0 || p.y == 0.0 || p.x == CANVAS.x || p.y == CANVAS.y;
            let f = s.field(*p, fraction) * z;
            if !on_border && f.abs() > h {
                return Err(format!(
                    "{:?} vertex {p} has field {f} px (step {h} px)",
                    l.level
                ));
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x7249_1a1d_5eed),
        failure_persistence: None,
        ..Config::default()
    })]

    #[test]
    fn random_strokes_give_valid_contours(c in case()) {
        let s = build(&c);
        let out = vectorize(&s, CANVAS).unwrap();
        prop_assert!(check_geometry(&out, CANVAS).is_ok(), "{:?}", check_geometry(&out, CANVAS));
        prop_assert!(check_on_contour(&s, &out).is_ok(), "{:?}", check_on_contour(&s, &out));
        if let Shape::Soft { inner_fraction } = out.shape {
            prop_assert!(inner_fraction >= s.hardness() && inner_fraction < 1.0);
        }
    }
}

/// The same property over many more cases and a seed from `VECTORIZE_SEED`:
/// `VECTORIZE_SEED=7 cargo test --release --lib vectorize::proptests::stress -- --ignored`
#[test]
#[ignore]
fn stress() {
    let seed = std::env::var("VECTORIZE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let config = Config {
        cases: 5000,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let stats = std::cell::Cell::new((0usize, 0usize, 0usize, 0usize));
    runner
        .run(&case(), |c| {
            let s = build(&c);
            let out = vectorize(&s, CANVAS).unwrap();
            let (mut cases, mut loops, mut soft, mut border) = stats.get();
            cases += 1;
            loops += out.contours.len();
            soft += usize::from(matches!(out.shape, Shape::Soft { .. }));
            border += usize::from(
                out.contours
                    .iter()
                    .flat_map(|l| &l.points)
                    .any(|p| p.x == 0.0 || p.y == 0.0 || p.x == CANVAS.x || p.y == CANVAS.y),
            );
            stats.set((cases, loops, soft, border));
            prop_assert!(
                check_geometry(&out, CANVAS).is_ok(),
                "{:?}",
                check_geometry(&out, CANVAS)
            );
            prop_assert!(
                check_on_contour(&s, &out).is_ok(),
                "{:?}",
                check_on_contour(&s, &out)
            );
            Ok(())
        })
        .unwrap();
    let (cases, loops, soft, border) = stats.get();
    eprintln!("{cases} cases: {loops} loops, {soft} soft, {border} touching the border");
}

/// Two dense loops a sub-pixel gap apart with radial noise as large as the gap, sampled on the
/// same rays (so the dense loops provably do not cross): unconstrained greedy pruning would make
/// them cross all the time; the pruned loops must not.
fn close_loops() -> impl Strategy<Value = (Vec<(Level, Vec<DVec2>)>, f64)> {
    (
        50usize..400,
        20.0f64..200.0,
        0.1f64..1.5,
        proptest::collection::vec((-0.45f64..0.45, -0.45f64..0.45), 400),
        any::<bool>(),
        prop_oneof![Just(1.0), Just(1e12)],
    )
        .prop_map(|(n, r, gap, noise, inner_level, zoom)| {
            let c = DVec2::new(500.0, 500.0);
            let ring = |radius: f64, pick: fn((f64, f64)) -> f64| -> Vec<DVec2> {
                (0..n)
                    .map(|k| {
                        let a = k as f64 / n as f64 * std::f64::consts::TAU;
                        c + DVec2::new(a.cos(), a.sin()) * (radius + pick(noise[k]) * gap) / zoom
                    })
                    .collect()
            };
            let outer = ring(r, |u| u.0);
            let mut inner = ring(r - gap, |u| u.1);
            let level = if inner_level {
                Level::Inner
            } else {
                Level::Outer
            };
            if level == Level::Outer {
                inner.reverse(); // a hole
            }
            (vec![(Level::Outer, outer), (level, inner)], zoom)
        })
}

proptest! {
    #![proptest_config(Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x00c1_05e1_00b5),
        failure_persistence: None,
        ..Config::default()
    })]

    #[test]
    fn pruning_close_loops_never_makes_them_meet((loops, zoom) in close_loops()) {
        let as_contours = |l: Vec<(Level, Vec<DVec2>)>| Contours {
            shape: Shape::Hard,
            contours: l.into_iter().map(|(level, points)| Contour { level, points }).collect(),
            grid_step: 1.0 / zoom,
        };
        // At zoom 1e12 a gap below an ulp (0.11 px) can already make the dense input touch.
        prop_assume!(check_geometry(&as_contours(loops.clone()), CANVAS).is_ok());
        let params = prune::Params { zoom, h: 1.0, canvas: CANVAS };
        let out = prune::prune(loops, &params);
        prop_assert_eq!(out.len(), 2);
        let c = as_contours(out);
        prop_assert!(check_geometry(&c, CANVAS).is_ok(), "{:?}", check_geometry(&c, CANVAS));
    }
}

/// Tangled strokes beyond the committed property: up to 300 samples, rough pressure (down to
/// 0), zoom up to 10^13, any window and canvas size (down to a thousandth of a unit), geometry
/// only: `VECTORIZE_SEED=3 cargo test --release --lib vectorize::proptests::stress_tangled --
/// --ignored`.
#[test]
#[ignore]
fn stress_tangled() {
    let seed = std::env::var("VECTORIZE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let config = Config {
        cases: 2000,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let strategy = (
        1usize..300,
        1.0f64..40.0,
        prop_oneof![
            Just(None),
            (0.0f64..=1.0).prop_map(Some),
            (0.85f64..1.0).prop_map(Some)
        ],
        0.0f64..13.0,
        (0.0f64..1.0, 0.0f64..1.0),
        proptest::collection::vec((-1.5f64..1.5, -1.5f64..1.5, 0.0f64..1.0), 300),
        (1u32..2000, 1u32..2000),
        prop_oneof![Just(1000.0f64), 0.001f64..2000.0],
        0u8..3,
    );
    runner
        .run(
            &strategy,
            |(n, radius, hardness, log_zoom, (u, v), steps, (width, height), size, rough)| {
                let z = 10f64.powf(log_zoom);
                let canvas = DVec2::new(size, size * 0.7);
                let anchor = DVec2::new(u * canvas.x, v * canvas.y);
                let kind =
                    hardness.map_or(BrushKind::Hard, |hardness| BrushKind::Soft { hardness });
                let mut s = stroke(
                    kind,
                    radius,
                    View {
                        center: anchor,
                        zoom: z,
                        width,
                        height,
                    },
                    &[],
                );
                let mut p = anchor;
                for &(dx, dy, w) in &steps[..n] {
                    p += DVec2::new(dx, dy) * radius / z;
                    let pressure = match rough {
                        0 => 1.0,
                        1 => w,
                        _ => (w * 4.0).min(1.0),
                    };
                    s.samples.push(Sample { pos: p, pressure });
                }
                let out = vectorize(&s, canvas).unwrap();
                let g = check_geometry(&out, canvas);
                prop_assert!(g.is_ok(), "{:?}", g);
                Ok(())
            },
        )
        .unwrap();
}
