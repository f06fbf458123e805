//! Strokes painted onto the canvas: shapes, colours and compositing (paper 4-5).

use crate::common::*;
use glam::DVec2;
use std::f64::consts::PI;
use tripaint::color::Rgba;

#[test]
fn a_dot_is_a_disc_of_the_brush_colour() {
    let c = paint(&blank(), &hard(20.0, RED, &[(500.0, 500.0)]));
    assert_eq!(color(&c, 500.0, 500.0), RED);
    assert_eq!(color(&c, 518.0, 500.0), RED);
    assert_eq!(color(&c, 500.0, 481.5), RED);
    assert_eq!(color(&c, 522.0, 500.0), Rgba::WHITE);
    assert_eq!(color(&c, 486.5, 486.5), RED); // 19.1 px from the centre (pruning is 0.5 px)
    assert_eq!(color(&c, 484.0, 484.0), Rgba::WHITE); // 22.6 px
    let s = c.stats();
    // A 0.5 px chord tolerance on a 20 px circle allows about 14 vertices.
    assert!(s.points >= 8 + 10 && s.points <= 8 + 40, "{s:?}");
}

#[test]
fn a_line_is_lean_after_pruning() {
    let line = hard(
        10.0,
        RED,
        &(0..60)
            .map(|i| (0.0 + i as f64 * 1000.0 / 59.0, 500.0))
            .collect::<Vec<_>>(),
    );
    let c = paint(&blank(), &line);
    let s = c.stats();
    // A 1000 px long, 20 px wide stroke (clipped at the canvas sides).
    assert!(s.points < 8 + 300, "{s:?}");
    assert_eq!(color(&c, 300.0, 505.0), RED);
    assert_eq!(color(&c, 300.0, 512.0), Rgba::WHITE);
    assert_eq!(
        color(&c, 0.5, 500.0),
        RED,
        "clipped at the canvas border, not short of it"
    );
}

#[test]
fn zero_length_and_repeated_samples_make_a_dot() {
    let one = paint(&blank(), &hard(10.0, RED, &[(300.0, 300.0)]));
    let many = paint(&blank(), &hard(10.0, RED, &[(300.0, 300.0); 500]));
    assert_eq!(one, many);
}

#[test]
fn a_c_has_no_paint_and_no_stroke_triangles_in_its_concavity() {
    let pts = arc((500.0, 500.0), 100.0, 0.25 * PI, 1.75 * PI, 80);
    let s = hard(12.0, BLUE, &pts);
    let c = paint(&blank(), &s);
    assert_eq!(color(&c, 500.0, 500.0), Rgba::WHITE);
    assert_eq!(color(&c, 580.0, 500.0), Rgba::WHITE);
    assert_eq!(color(&c, 400.0, 500.0), BLUE);
    let mesh = blank().stroke_mesh(&s).unwrap();
    assert!(!mesh.triangles.is_empty());
    for t in &mesh.triangles {
        let ctr = (mesh.points[t[0]] + mesh.points[t[1]] + mesh.points[t[2]]) / 3.0;
        let d = (ctr - DVec2::new(500.0, 500.0)).length();
        assert!(
            (d - 100.0).abs() < 14.0,
            "stroke triangle at {ctr} lies outside the C"
        );
    }
}

#[test]
fn an_o_and_a_figure_eight_have_holes() {
    let o = hard(10.0, RED, &arc((500.0, 500.0), 80.0, 0.0, 2.0 * PI, 90));
    let c = paint(&blank(), &o);
    assert_eq!(color(&c, 500.0, 500.0), Rgba::WHITE);
    assert_eq!(color(&c, 580.0, 500.0), RED);
    assert_eq!(color(&c, 700.0, 500.0), Rgba::WHITE);

    // A lemniscate: two lobes, each with a hole.
    let eight: Vec<(f64, f64)> = (0..=200)
        .map(|i| {
            let t = i as f64 / 200.0 * 2.0 * PI;
            let d = 1.0 + t.sin().powi(2);
            (
                500.0 + 250.0 * t.cos() / d,
                500.0 + 250.0 * t.sin() * t.cos() / d,
            )
        })
        .collect();
    let c = paint(&blank(), &hard(8.0, BLUE, &eight));
    assert_eq!(color(&c, 500.0, 500.0), BLUE, "the crossing is painted");
    assert_eq!(color(&c, 660.0, 500.0), Rgba::WHITE, "right hole");
    assert_eq!(color(&c, 340.0, 500.0), Rgba::WHITE, "left hole");
    assert_eq!(color(&c, 750.0, 500.0), BLUE);
    assert_eq!(color(&c, 500.0, 300.0), Rgba::WHITE);
}

#[test]
fn soft_strokes_are_exact_gradients_between_their_contours() {
    // Radius 40, hardness 0.5: opaque within 20, linear to 0 at 40.
    let c = paint(
        &blank(),
        &soft(40.0, 0.5, BLUE, &[(300.0, 500.0), (700.0, 500.0)]),
    );
    let at = |dy: f64| color(&c, 500.0, 500.0 + dy);
    assert_close(at(0.0), BLUE, 0.5);
    assert_close(at(19.0), BLUE, 0.5);
    // Midway the brush is half transparent: half blue over white. Pruning may move a contour
    // by up to 0.5 px of the 20 px falloff, 2.5% or 6.4/255, hence the tolerance.
    assert_close(at(30.0), Rgba::new(0.5, 0.5, 1.0, 1.0), 7.0);
    assert_close(at(25.0), Rgba::new(0.25, 0.25, 1.0, 1.0), 7.0);
    assert_close(at(41.0), Rgba::WHITE, 0.5);
    assert_close(at(-30.0), Rgba::new(0.5, 0.5, 1.0, 1.0), 7.0);
}

#[test]
fn translucent_over_opaque_blends() {
    let c = paint(&blank(), &hard(30.0, BLUE, &[(500.0, 500.0)]));
    let c = paint(
        &c,
        &hard(10.0, Rgba::new(1.0, 0.0, 0.0, 0.5), &[(500.0, 500.0)]),
    );
    assert_eq!(color(&c, 500.0, 500.0), Rgba::new(0.5, 0.0, 0.5, 1.0));
    assert_eq!(color(&c, 520.0, 500.0), BLUE);
    assert_eq!(color(&c, 540.0, 500.0), Rgba::WHITE);
}

#[test]
fn red_over_blue_crossing_has_the_four_colours_of_figure_7() {
    let blue = Rgba::new(0.0, 0.0, 1.0, 0.8);
    let red = Rgba::new(1.0, 0.0, 0.0, 0.6);
    let c = paint(
        &blank(),
        &hard(15.0, blue, &[(500.0, 200.0), (500.0, 800.0)]),
    );
    let c = paint(&c, &hard(15.0, red, &[(200.0, 500.0), (800.0, 500.0)]));
    let white = Rgba::WHITE;
    let b = blue.over(white);
    let r = red.over(white);
    let rb = red.over(b);
    assert_eq!(color(&c, 500.0, 500.0), rb);
    assert_eq!(color(&c, 500.0, 300.0), b);
    assert_eq!(color(&c, 300.0, 500.0), r);
    assert_eq!(color(&c, 300.0, 300.0), white);
    // The intersection points: four boundary edges, four arcs, one of each colour.
    let mut crossings = 0;
    for arcs in c.arcs().values().filter(|a| a.len() == 4) {
        let mut got: Vec<[u8; 4]> = arcs.0.iter().map(|(_, col)| col.to_rgba8()).collect();
        got.sort();
        let mut want: Vec<[u8; 4]> = [white, b, r, rb].iter().map(|c| c.to_rgba8()).collect();
        want.sort();
        assert_eq!(got, want);
        crossings += 1;
    }
    assert_eq!(
        crossings, 4,
        "two boundaries of each stroke cross at four points"
    );
}

#[test]
fn strokes_outside_the_canvas_change_nothing() {
    let before = paint(&blank(), &hard(10.0, RED, &[(500.0, 500.0)]));
    let after = paint(
        &before,
        &hard(10.0, BLUE, &[(-100.0, -100.0), (-50.0, -200.0)]),
    );
    assert_eq!(before, after);
    let half = paint(&before, &hard(20.0, BLUE, &[(1000.0, 500.0)]));
    assert_eq!(color(&half, 995.0, 500.0), BLUE);
    assert!(half.points().values().all(|p| p.x <= 1000.0));
}

#[test]
fn the_old_canvas_is_untouched() {
    let a = paint(&blank(), &hard(10.0, RED, &[(500.0, 500.0)]));
    let copy = a.clone();
    let b = paint(&a, &hard(30.0, BLUE, &[(500.0, 500.0)]));
    assert_eq!(a, copy);
    assert_eq!(color(&a, 500.0, 500.0), RED);
    assert_eq!(color(&b, 500.0, 500.0), BLUE);
}

#[test]
fn deep_zoom_strokes_are_as_exact_as_at_zoom_one() {
    let mut c = blank();
    let p = DVec2::new(500.0, 500.0);
    for (k, zoom) in [1.0, 1e3, 1e6, 1e9, 1e12].into_iter().enumerate() {
        let mut s = hard(20.0, if k % 2 == 0 { RED } else { BLUE }, &[(p.x, p.y)]);
        s.view = view_at(p, zoom);
        c = paint(&c, &s);
        // 19 px from the centre at this zoom is inside; 21 px is outside.
        let inside = c.color_at(p + DVec2::new(19.0 / zoom, 0.0)).unwrap();
        assert_eq!(inside, s.brush.color, "zoom {zoom}");
    }
    // Each nested dot shows its own colour in the ring between it and the next one in.
    for (dx, want) in [
        (15.0, RED),
        (0.015, BLUE),
        (1.5e-5, RED),
        (1.5e-8, BLUE),
        (1e-11, RED),
        (25.0, Rgba::WHITE),
    ] {
        assert_eq!(
            c.color_at(p + DVec2::new(dx, 0.0)).unwrap(),
            want,
            "at +{dx}"
        );
    }
}

#[test]
fn nearly_coincident_points_merge_instead_of_making_slivers() {
    let c = paint(&blank(), &hard(20.0, RED, &[(500.0, 500.0)]));
    // The same dot again, shifted by a millionth of a pixel: its contour points land within the
    // merge tolerance of the first dot's, so no new points appear.
    let again = paint(&c, &hard(20.0, BLUE, &[(500.0 + 1e-6, 500.0)]));
    assert_eq!(again.stats().points, c.stats().points);
    assert_eq!(color(&again, 500.0, 500.0), BLUE);
    assert_eq!(color(&again, 530.0, 500.0), Rgba::WHITE);
}

/// A soft stroke across an old hard edge needs no refinement points away from its round ends:
/// over flat paint on either side, a straight falloff is exactly linear. Its corners on the old
/// edge have one colour per side, and the refinement must compare each face with its own side's
/// (it once read whichever side a walk ended in, and refined along the edge for nothing).
#[test]
fn a_soft_stroke_across_an_old_edge_is_refined_only_at_its_ends() {
    // Black on the left of x = 550 (a straight capsule side), white on the right.
    let black = Rgba::new(0.0, 0.0, 0.0, 1.0);
    let base = paint(
        &blank(),
        &hard(300.0, black, &[(250.0, -200.0), (250.0, 1200.0)]),
    );
    let (x0, x1, r) = (400.0, 700.0, 30.0);
    let brush = Rgba::new(1.0, 0.2, 0.1, 0.6);
    let s = soft(r, 0.3, brush, &[(x0, 500.0), (x1, 500.0)]);
    let c = paint(&base, &s);
    let d = c.delta_from(&base).expect("a child of its parent");
    // Refinement points are the new points on no boundary.
    let interior: Vec<DVec2> = d
        .points_added
        .iter()
        .filter(|(id, _)| !c.edges().iter().any(|(a, b)| a == *id || b == *id))
        .map(|&(_, p)| p)
        .collect();
    let misplaced: Vec<&DVec2> = interior
        .iter()
        .filter(|p| (p.x - x0).abs() > 1.5 * r && (p.x - x1).abs() > 1.5 * r)
        .collect();
    assert!(
        misplaced.is_empty(),
        "{} of {} refinement points away from the ends, e.g. {:?}",
        misplaced.len(),
        interior.len(),
        misplaced.first()
    );
    // The colours on both sides of the old edge, mid-falloff: the stroke over black and over
    // white (coverage 0.5 halfway down the falloff, 19.5 px from the axis).
    assert_close(
        color(&c, 530.0, 519.5),
        brush.with_coverage(0.5).over(black),
        7.0,
    );
    assert_close(
        color(&c, 570.0, 519.5),
        brush.with_coverage(0.5).over(Rgba::WHITE),
        7.0,
    );
}
