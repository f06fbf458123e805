//! The editor driven as a user drives it: egui_kittest runs the real app (its wgpu renderer on
//! lavapipe without a GPU) and feeds it pointer and key events; the tests read the app's state
//! and the rendered window's pixels.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use glam::DVec2;

use tripaint::app::compare::{CompareMode, Source};
use tripaint::app::{AppOptions, Recovery, TripaintApp};
use tripaint::color::Rgba;
use tripaint::history::History;

use crate::common::Scratch;

const SIZE: [f32; 2] = [1000.0, 700.0];

fn app(options: AppOptions) -> Harness<'static, TripaintApp> {
    let mut h = Harness::builder()
        .with_size(SIZE)
        .wgpu()
        .build_eframe(move |cc| TripaintApp::new(cc, options));
    // The first frames lay the panels out and fit the camera.
    h.run_steps(3);
    h
}

/// Steps the app until `done` holds (the worker runs in real time), or fails after a while.
fn step_until(h: &mut Harness<'_, TripaintApp>, what: &str, done: impl Fn(&TripaintApp) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
        h.step();
    }
    h.step();
}

fn settled(app: &TripaintApp) -> bool {
    app.editor.pending.is_empty() && app.editor.busy().is_none()
}

/// The window position (egui points) of canvas point `p`.
fn window_pos(h: &Harness<'_, TripaintApp>, p: DVec2) -> Pos2 {
    let app = h.state();
    let rect = app.canvas_frame.expect("the canvas was laid out").rect;
    let s = app.editor.view().to_screen(p);
    Pos2::new(rect.min.x + s.x as f32, rect.min.y + s.y as f32)
}

/// Drags the primary button through canvas points `path`, as a mouse does.
fn drag(h: &mut Harness<'_, TripaintApp>, path: &[DVec2]) {
    let pts: Vec<Pos2> = path.iter().map(|&p| window_pos(h, p)).collect();
    h.event(Event::PointerMoved(pts[0]));
    h.step();
    h.event(Event::PointerButton {
        pos: pts[0],
        button: PointerButton::Primary,
        pressed: true,
        modifiers: Modifiers::NONE,
    });
    h.step();
    for &p in &pts[1..] {
        h.event(Event::PointerMoved(p));
        h.step();
    }
    h.event(Event::PointerButton {
        pos: *pts.last().unwrap(),
        button: PointerButton::Primary,
        pressed: false,
        modifiers: Modifiers::NONE,
    });
    h.step();
}

/// A horizontal stroke across the canvas at height `y`.
fn paint_line(h: &mut Harness<'_, TripaintApp>, y: f64) {
    let path: Vec<DVec2> = (0..=10)
        .map(|i| DVec2::new(300.0 + 60.0 * i as f64, y))
        .collect();
    drag(h, &path);
    step_until(h, "the commit", settled);
}

/// The rendered pixel at canvas point `p`.
fn pixel(h: &mut Harness<'_, TripaintApp>, p: DVec2) -> [u8; 4] {
    let pos = window_pos(h, p);
    let ppp = h.ctx.pixels_per_point();
    let image = h.render().expect("the window renders");
    image
        .get_pixel((pos.x * ppp) as u32, (pos.y * ppp) as u32)
        .0
}

fn set_color(h: &mut Harness<'_, TripaintApp>, c: Rgba) {
    h.state_mut().editor.tools.color = c;
    h.state_mut().editor.tools.size = 10.0;
}

/// Checks the window against its snapshot image in tests/snapshots/ (written with
/// UPDATE_SNAPSHOTS=1), status bar included: what in it varies from run to run is pinned
/// first (the last commit's time, and a passing message, which goes away after a few seconds
/// and so would be there or not by how fast the machine is).
fn snapshot(h: &mut Harness<'_, TripaintApp>, name: &str) {
    let editor = &mut h.state_mut().editor;
    if editor.last_commit.is_some() {
        editor.last_commit = Some(Duration::from_millis(12));
    }
    if editor.status.as_ref().is_some_and(|s| !s.error) {
        editor.status = None;
    }
    h.step();
    h.snapshot(name);
}

fn key(h: &mut Harness<'_, TripaintApp>, modifiers: Modifiers, key: egui::Key) {
    h.key_press_modifiers(modifiers, key);
    h.step();
}

fn same_history(a: &History, b: &History) {
    assert_eq!(a.len(), b.len());
    assert_eq!(a.current_id(), b.current_id());
    for ((_, x), (_, y)) in a.timeline().zip(b.timeline()) {
        assert_eq!(x.parent, y.parent);
        assert_eq!(x.stroke, y.stroke);
        assert!(x.canvas == y.canvas);
    }
}

/// A file dropped on the window, as the integration hands it over.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

const RED: Rgba = Rgba([0.9, 0.1, 0.1, 1.0]);
const BLUE: Rgba = Rgba([0.1, 0.2, 0.9, 1.0]);

fn close(a: [u8; 4], b: [u8; 4]) -> bool {
    a.iter().zip(b).all(|(&x, y)| x.abs_diff(y) <= 3)
}

#[test]
fn a_drag_paints_a_stroke_that_undo_removes_and_redo_brings_back() {
    let mut h = app(AppOptions::default());
    let on = DVec2::new(600.0, 400.0);
    let white = pixel(&mut h, on);
    assert!(close(white, [255, 255, 255, 255]), "{white:?}");
    set_color(&mut h, RED);
    paint_line(&mut h, 400.0);
    let app = h.state();
    assert_eq!(app.editor.history().len(), 2);
    assert_eq!(app.editor.history().current_id(), 1);
    assert_eq!(app.editor.shown_canvas().color_at(on), Some(RED));
    assert!(app.editor.is_dirty());
    let red = pixel(&mut h, on);
    assert!(
        close(red, RED.to_rgba8()),
        "the canvas under the stroke shows {red:?}"
    );
    // Off the stroke the canvas stays white.
    assert!(close(pixel(&mut h, DVec2::new(600.0, 300.0)), [255; 4]));
    snapshot(&mut h, "editor_after_one_stroke");

    key(&mut h, Modifiers::COMMAND, egui::Key::Z);
    step_until(&mut h, "undo", |a| a.editor.history().current_id() == 0);
    assert!(close(pixel(&mut h, on), [255; 4]));
    key(&mut h, Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    step_until(&mut h, "redo", |a| a.editor.history().current_id() == 1);
    assert!(close(pixel(&mut h, on), RED.to_rgba8()));
    key(&mut h, Modifiers::COMMAND, egui::Key::Z);
    step_until(&mut h, "undo", |a| a.editor.history().current_id() == 0);
    key(&mut h, Modifiers::COMMAND, egui::Key::Y);
    step_until(&mut h, "Ctrl+Y redo", |a| {
        a.editor.history().current_id() == 1
    });
}

#[test]
fn the_timeline_shows_a_chosen_snapshot_and_painting_there_makes_a_branch() {
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 200.0);
    set_color(&mut h, BLUE);
    paint_line(&mut h, 400.0);
    paint_line(&mut h, 600.0);
    assert_eq!(h.state().editor.history().len(), 4);

    h.get_by_role_and_label(egui::accesskit::Role::Slider, "snapshot")
        .set_value_accesskit(1.0);
    h.step();
    step_until(&mut h, "the jump", |a| a.editor.history().current_id() == 1);
    assert_eq!(h.state().editor.shown_id(), 1);
    // Snapshot 1 has the red line and not the blue ones.
    assert!(close(
        pixel(&mut h, DVec2::new(600.0, 200.0)),
        RED.to_rgba8()
    ));
    assert!(close(pixel(&mut h, DVec2::new(600.0, 400.0)), [255; 4]));

    // Painting there starts a branch beside 2 -> 3.
    set_color(&mut h, RED);
    paint_line(&mut h, 500.0);
    let history = h.state().editor.history();
    assert_eq!(history.len(), 5);
    assert_eq!(history.node(4).unwrap().parent, Some(1));
    assert_eq!(history.node(1).unwrap().children, vec![2, 4]);
    assert_eq!(history.branches(), vec![3, 4]);
    snapshot(&mut h, "editor_branch");
}

#[test]
fn undo_then_paint_branches_and_nothing_is_lost() {
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 300.0);
    paint_line(&mut h, 500.0);
    key(&mut h, Modifiers::COMMAND, egui::Key::Z);
    step_until(&mut h, "undo", |a| a.editor.history().current_id() == 1);
    set_color(&mut h, BLUE);
    paint_line(&mut h, 400.0);
    let history = h.state().editor.history();
    assert_eq!(history.len(), 4);
    assert_eq!(history.current_id(), 3);
    assert_eq!(history.node(1).unwrap().children, vec![2, 3]);
    // The undone stroke is still in its branch.
    assert_eq!(
        history
            .canvas(2)
            .unwrap()
            .color_at(DVec2::new(600.0, 500.0)),
        Some(RED)
    );
    assert!(close(
        pixel(&mut h, DVec2::new(600.0, 400.0)),
        BLUE.to_rgba8()
    ));
    assert!(close(pixel(&mut h, DVec2::new(600.0, 500.0)), [255; 4]));
}

#[test]
fn save_then_open_restores_the_same_history() {
    let dir = Scratch::new("editor-save");
    let file = dir.join("painting.tri");
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 300.0);
    key(&mut h, Modifiers::COMMAND, egui::Key::Z);
    step_until(&mut h, "undo", |a| a.editor.history().current_id() == 0);
    paint_line(&mut h, 500.0);
    // The file dialog's answer, given directly; later saves go to the same file with Ctrl+S.
    h.state_mut().editor.save_to(file.clone());
    step_until(&mut h, "the save", |a| !a.editor.is_dirty());
    paint_line(&mut h, 600.0);
    assert!(h.state().editor.is_dirty());
    key(&mut h, Modifiers::COMMAND, egui::Key::S);
    step_until(&mut h, "Ctrl+S", |a| !a.editor.is_dirty() && settled(a));
    let painted = h.state().editor.history().clone();
    assert_eq!(painted.len(), 4);

    // Opened at start, as `tripaint FILE.tri` does.
    let mut opened = app(AppOptions {
        open: Some(file.clone()),
        recovery: None,
    });
    step_until(&mut opened, "the load", |a| a.editor.history().len() == 4);
    same_history(&painted, opened.state().editor.history());
    assert_eq!(
        opened.state().editor.doc.path.as_deref(),
        Some(file.as_path())
    );
    assert!(!opened.state().editor.is_dirty());
    assert!(close(
        pixel(&mut opened, DVec2::new(600.0, 600.0)),
        RED.to_rgba8()
    ));

    // Dropped on the window, a file opens too.
    let mut dropped = app(AppOptions::default());
    dropped
        .input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(file.clone())));
    dropped.step();
    step_until(&mut dropped, "the dropped file", |a| {
        a.editor.history().len() == 4
    });
    same_history(&painted, dropped.state().editor.history());
}

#[test]
fn autosave_recovery_restores_the_history_after_a_crash() {
    let dir = Scratch::new("editor-recovery");
    let recovery = Recovery::new(dir.join("recovery.tri"));
    let options = AppOptions {
        open: None,
        recovery: Some(recovery.clone()),
    };
    let mut h = app(options.clone());
    set_color(&mut h, BLUE);
    paint_line(&mut h, 300.0);
    paint_line(&mut h, 450.0);
    let painted = h.state().editor.history().clone();
    step_until(&mut h, "the autosave", |_| recovery.pending().is_some());
    // The process dies without asking about the unsaved changes.
    drop(h);

    let mut next = app(options);
    next.get_by_label("Restore").click();
    next.step();
    step_until(&mut next, "the restore", |a| a.editor.history().len() == 3);
    same_history(&painted, next.state().editor.history());
    assert!(
        next.state().editor.is_dirty(),
        "restored work is not saved yet"
    );
    assert!(close(
        pixel(&mut next, DVec2::new(600.0, 450.0)),
        BLUE.to_rgba8()
    ));
}

#[test]
fn zoom_stops_at_the_engine_limit_with_a_message() {
    let mut h = app(AppOptions::default());
    let at = window_pos(&h, DVec2::new(600.0, 400.0));
    h.event(Event::PointerMoved(at));
    for _ in 0..200 {
        h.event(Event::MouseWheel {
            unit: egui::MouseWheelUnit::Line,
            delta: egui::vec2(0.0, 1.0),
            phase: egui::TouchPhase::Move,
            source: egui::MouseWheelSource::Unknown,
            modifiers: Modifiers::NONE,
        });
        h.step();
    }
    let editor = &h.state().editor;
    let zoom = editor.view().zoom;
    assert!(
        (1e12..=tripaint::stroke::MAX_ZOOM).contains(&zoom),
        "zoom {zoom}"
    );
    let status = editor.status.as_ref().expect("a message");
    assert!(
        status.error && status.text.contains("deepest zoom"),
        "{}",
        status.text
    );
    // Still about the cursor: the canvas point under it stayed.
    let rect = h.state().canvas_frame.unwrap().rect;
    let px = DVec2::new((at.x - rect.min.x) as f64, (at.y - rect.min.y) as f64);
    let under = editor.to_canvas(px);
    assert!(
        (under - DVec2::new(600.0, 400.0)).length() < 1e-3,
        "{under}"
    );
    // Back out to about 10^12 (twelve notches of 1.2 are a factor 8.9) and paint there: a
    // short stroke lands where the cursor is.
    for _ in 0..12 {
        h.event(Event::MouseWheel {
            unit: egui::MouseWheelUnit::Line,
            delta: egui::vec2(0.0, -1.0),
            phase: egui::TouchPhase::Move,
            source: egui::MouseWheelSource::Unknown,
            modifiers: Modifiers::NONE,
        });
        h.step();
    }
    let zoom = h.state().editor.view().zoom;
    assert!((5e11..2e12).contains(&zoom), "zoom {zoom}");
    set_color(&mut h, RED);
    let p0 = h.state().editor.to_canvas(px);
    let p1 = h.state().editor.to_canvas(px + DVec2::new(40.0, 0.0));
    drag(&mut h, &[p0, p1]);
    step_until(&mut h, "the deep commit", settled);
    let editor = &h.state().editor;
    assert_eq!(editor.history().len(), 2, "{:?}", editor.status);
    assert!(close(pixel(&mut h, (p0 + p1) * 0.5), RED.to_rgba8()));
    let editor = &h.state().editor;
    assert_eq!(editor.shown_canvas().color_at((p0 + p1) * 0.5), Some(RED));
    key(&mut h, Modifiers::COMMAND, egui::Key::Num0);
    assert!(h.state().editor.view().zoom < 1.0);
}

#[test]
fn a_saved_file_carries_a_preview_that_opening_shows_before_the_history() {
    let dir = Scratch::new("editor-preview");
    let file = dir.join("painting.tri");
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 400.0);
    h.state_mut().editor.save_to(file.clone());
    step_until(&mut h, "the save", |a| !a.editor.is_dirty() && settled(a));
    let preview = tripaint::io::preview::read(&file)
        .unwrap()
        .expect("the editor's save stores a preview");
    assert_eq!(preview.snapshot, 1);
    assert_eq!(preview.canvas_size, DVec2::new(1200.0, 800.0));
    assert_eq!((preview.image.width, preview.image.height), (1024, 683));
    // Pixel for pixel the render of the snapshot it names, as the reopened file holds it.
    let saved = tripaint::io::load(&file, |_, _| {}).unwrap();
    let pictured = saved.canvas(preview.snapshot).unwrap();
    assert!(preview.image == tripaint::app::worker::preview_image(pictured));
    // The picture is the painting: red on the line (y 400 of 800 is row 341), white off it.
    let at = |x: f64, y: f64| {
        let s = 1024.0 / 1200.0;
        preview.image.get((x * s) as u32, (y * s) as u32)
    };
    assert!(
        close(at(600.0, 400.0), RED.to_rgba8()),
        "{:?}",
        at(600.0, 400.0)
    );
    assert!(close(at(600.0, 200.0), [255; 4]));

    // Dropped on a fresh window: the preview is on screen in the very frame the file is
    // dropped, before the worker has built anything.
    let mut next = app(AppOptions::default());
    next.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(file.clone())));
    next.step();
    let editor = &next.state().editor;
    assert!(editor.opening.as_ref().is_some_and(|o| o.preview.is_some()));
    assert_eq!(editor.history().len(), 1, "the history is not there yet");
    let red = pixel(&mut next, DVec2::new(600.0, 400.0));
    assert!(close(red, RED.to_rgba8()), "the preview shows {red:?}");
    assert!(close(pixel(&mut next, DVec2::new(600.0, 200.0)), [255; 4]));
    // Painting waits for the history.
    let on = next
        .state()
        .editor
        .view()
        .to_screen(DVec2::new(600.0, 600.0));
    next.state_mut().editor.begin_stroke(on, 1.0);
    let editor = &next.state().editor;
    assert!(editor.gesture.is_none());
    assert!(
        editor
            .status
            .as_ref()
            .is_some_and(|s| s.text.contains("Still opening")),
        "{:?}",
        editor.status
    );
    step_until(&mut next, "the load", |a| a.editor.opening.is_none());
    assert_eq!(next.state().editor.history().len(), 2);
    assert!(close(
        pixel(&mut next, DVec2::new(600.0, 400.0)),
        RED.to_rgba8()
    ));
    set_color(&mut next, BLUE);
    paint_line(&mut next, 600.0);
    assert_eq!(next.state().editor.history().len(), 3);
}

#[test]
fn comparing_with_a_file_that_shares_the_history_marks_only_what_differs() {
    let dir = Scratch::new("editor-compare-file");
    let other = dir.join("version-a.tri");
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 200.0);
    paint_line(&mut h, 350.0);
    h.state_mut().editor.save_to(other.clone());
    step_until(&mut h, "the save", |a| !a.editor.is_dirty() && settled(a));
    // The document goes on past what the file holds.
    set_color(&mut h, BLUE);
    paint_line(&mut h, 550.0);
    assert_eq!(h.state().editor.history().current_id(), 3);

    // The file dialog's answer, given directly.
    h.state_mut().editor.compare_with_file(other.clone());
    step_until(&mut h, "the second file", |a| {
        a.editor.other.loaded.is_some()
    });
    let editor = &h.state().editor;
    let file = editor.other.loaded.clone().unwrap();
    let status = &editor.status.as_ref().unwrap().text;
    assert_eq!(
        status, "version-a.tri shares 3 of its 3 snapshots with this painting",
        "{status}"
    );
    assert!(file.grafted.related());
    assert_eq!(
        file.shared(),
        3,
        "the file's three snapshots are the document's"
    );
    let c = editor.compare.expect("the compare view is on");
    assert_eq!(
        (c.source, c.other, c.mode),
        (Source::OtherFile, 2, CompareMode::Highlight)
    );
    h.step();
    step_until(&mut h, "the changed triangles", |a| !a.is_finding_changes());
    // The file's snapshot lacks the blue line: the triangles the blue stroke rewrote are
    // tinted (the paper it crossed; the engine may also re-triangulate the next red line,
    // whose picture stays the same); the red line far from it and the paper above it, which
    // both have untouched, are greyed out.
    let tinted = pixel(&mut h, DVec2::new(600.0, 550.0));
    let shared = pixel(&mut h, DVec2::new(600.0, 200.0));
    let paper = pixel(&mut h, DVec2::new(600.0, 100.0));
    let grey = |p: [u8; 4]| p[0].abs_diff(p[1]) < 8 && p[1].abs_diff(p[2]) < 8;
    assert!(tinted[0] > tinted[2] + 60, "tint {tinted:?}");
    assert!(grey(paper) && paper[0] < 200, "paper {paper:?}");
    assert!(
        shared[0] < 200 && !close(shared, RED.to_rgba8()),
        "{shared:?}"
    );
    snapshot(&mut h, "editor_compare_file");

    // Another painting altogether: compared as pictures, no changed triangles offered.
    let unrelated = dir.join("other.tri");
    let blank = tripaint::canvas::Canvas::blank(1200.0, 800.0, Rgba::BLACK).unwrap();
    tripaint::io::save(&History::new(blank), &unrelated).unwrap();
    h.state_mut().editor.compare_with_file(unrelated);
    step_until(&mut h, "the unrelated file", |a| {
        a.editor
            .other
            .loaded
            .as_ref()
            .is_some_and(|f| !f.grafted.related())
    });
    let c = h.state().editor.compare.unwrap();
    assert_eq!(
        (c.source, c.other, c.mode),
        (Source::OtherFile, 0, CompareMode::SideBySide)
    );
    let status = &h.state().editor.status.as_ref().unwrap().text;
    assert!(status.contains("another painting"), "{status}");
}

/// The onion skin and the difference come from CPU renders made off the UI thread; the onion
/// slider mixes them as they are drawn, without rendering again.
#[test]
fn onion_skin_and_difference_show_the_two_snapshots() {
    let mut h = app(AppOptions::default());
    set_color(&mut h, RED);
    paint_line(&mut h, 300.0);
    set_color(&mut h, BLUE);
    paint_line(&mut h, 550.0);
    h.state_mut().editor.compare = Some(tripaint::app::compare::Compare {
        source: Source::ThisHistory,
        other: 1,
        mode: CompareMode::Onion,
        onion: 0.5,
    });
    h.step();
    step_until(&mut h, "the renders", |a| !a.is_finding_changes());
    let (blue_line, red_line) = (DVec2::new(600.0, 550.0), DVec2::new(600.0, 300.0));
    // Half the blue line over the paper snapshot 1 has there.
    let mixed = pixel(&mut h, blue_line);
    let half: [u8; 4] = std::array::from_fn(|i| BLUE.to_rgba8()[i].midpoint(255));
    assert!(close(mixed, half), "onion {mixed:?}, not {half:?}");
    assert!(close(pixel(&mut h, red_line), RED.to_rgba8()));
    snapshot(&mut h, "editor_compare_onion");

    let set = |h: &mut Harness<'_, TripaintApp>, mode, onion| {
        let c = h.state_mut().editor.compare.as_mut().unwrap();
        (c.mode, c.onion) = (mode, onion);
        h.step();
        assert!(
            !h.state().is_finding_changes(),
            "rendered again for {mode:?}"
        );
    };
    set(&mut h, CompareMode::Onion, 1.0);
    assert!(
        close(pixel(&mut h, blue_line), [255; 4]),
        "snapshot 1 alone"
    );
    set(&mut h, CompareMode::Onion, 0.0);
    assert!(close(pixel(&mut h, blue_line), BLUE.to_rgba8()));
    // Magenta where they differ, the faded grey of the shown snapshot where they agree.
    set(&mut h, CompareMode::Difference, 0.0);
    let changed = pixel(&mut h, blue_line);
    assert!(
        changed[1] == 0 && changed[0] > 200 && changed[0] == changed[2],
        "{changed:?}"
    );
    let [r, g, b, _] = RED.to_rgba8().map(u32::from);
    let red_grey = (128 + (r + g + b) / 3 / 2) as u8;
    assert!(
        close(pixel(&mut h, red_line), [red_grey, red_grey, red_grey, 255]),
        "{:?}",
        pixel(&mut h, red_line)
    );

    // Another view renders again; meanwhile the last renders are drawn where they belong.
    h.state_mut().editor.camera.as_mut().unwrap().zoom *= 2.0;
    h.step();
    assert!(h.state().is_finding_changes());
    let stale = pixel(&mut h, blue_line);
    assert!(stale[1] == 0 && stale[0] > 200, "{stale:?}");
    step_until(&mut h, "the renders", |a| !a.is_finding_changes());
    let changed = pixel(&mut h, blue_line);
    assert!(changed[1] == 0 && changed[0] > 200, "{changed:?}");
}

/// A pen's force arrives as touch events before the pointer moves; each sample takes the force
/// reported last, and a mouse (no force) paints at full pressure.
#[test]
fn pen_force_becomes_the_samples_pressure() {
    let mut h = app(AppOptions::default());
    set_color(&mut h, BLUE);
    let pts: Vec<Pos2> = (0..=6)
        .map(|i| window_pos(&h, DVec2::new(300.0 + 100.0 * i as f64, 400.0)))
        .collect();
    let touch = |h: &Harness<'_, TripaintApp>, pos: Pos2, phase, force: f32| {
        h.event(Event::Touch {
            device_id: egui::TouchDeviceId(1),
            id: egui::TouchId(0),
            phase,
            pos,
            force: Some(force),
        });
        h.event(Event::PointerMoved(pos));
    };
    touch(&h, pts[0], egui::TouchPhase::Start, 0.25);
    h.drag_at(pts[0]);
    h.step();
    for (i, &p) in pts.iter().enumerate().skip(1) {
        touch(&h, p, egui::TouchPhase::Move, 0.25 + 0.125 * i as f32);
        h.step();
    }
    h.drop_at(pts[6]);
    h.step();
    step_until(&mut h, "the commit", settled);
    let history = h.state().editor.history();
    let stroke = history.node(1).unwrap().stroke.clone().unwrap();
    let pressures: Vec<f64> = stroke.samples.iter().map(|s| s.pressure).collect();
    assert_eq!(pressures.first(), Some(&0.25), "{pressures:?}");
    assert_eq!(pressures.last(), Some(&1.0), "{pressures:?}");
    assert!(pressures.windows(2).all(|w| w[0] <= w[1]), "{pressures:?}");
    assert!(stroke.sample_radius(0) < stroke.sample_radius(stroke.samples.len() - 1));

    // The mouse reports no force.
    paint_line(&mut h, 600.0);
    let history = h.state().editor.history();
    let stroke = history.node(2).unwrap().stroke.clone().unwrap();
    assert!(stroke.samples.iter().all(|s| s.pressure == 1.0));
}

#[test]
fn the_history_panel_counts_in_words() {
    let mut h = app(AppOptions::default());
    h.get_by_label("1 snapshot, 1 branch tip");
    set_color(&mut h, RED);
    paint_line(&mut h, 300.0);
    h.step();
    h.get_by_label("2 snapshots, 1 branch tip");
}

/// Dragging the timeline passes through every snapshot of a long history, not only round
/// numbers: egui's slider snaps a drag to the simplest value within a pixel of the pointer
/// unless told not to ("smart aim"), which skipped most snapshots of a long history.
#[test]
fn dragging_the_timeline_shows_every_snapshot() {
    let dir = Scratch::new("editor-timeline");
    let file = dir.join("long.tri");
    let blank = tripaint::canvas::Canvas::blank(1200.0, 800.0, Rgba::WHITE).unwrap();
    let mut history = History::new(blank);
    let strokes = 300;
    for i in 0..strokes {
        let x = 20.0 + 3.5 * i as f64;
        let dab =
            tripaint::stroke::Stroke::hard(2.0, Rgba::BLACK).through([(x, 100.0), (x, 104.0)]);
        history.paint(dab).unwrap();
    }
    tripaint::io::save(&history, &file).unwrap();
    let mut h = app(AppOptions {
        open: Some(file),
        recovery: None,
    });
    step_until(&mut h, "the load", |a| {
        a.editor.history().len() == strokes + 1 && settled(a)
    });
    let rail = h
        .get_by_role_and_label(egui::accesskit::Role::Slider, "snapshot")
        .rect();
    // Far finer moves than one snapshot each, end to end.
    let moves = 4 * (strokes + 1);
    let at = |i: usize| {
        Pos2::new(
            rail.min.x + rail.width() * i as f32 / moves as f32,
            rail.center().y,
        )
    };
    h.event(Event::PointerMoved(at(0)));
    h.drag_at(at(0));
    h.step();
    let mut shown = std::collections::BTreeSet::new();
    for i in 1..=moves {
        h.event(Event::PointerMoved(at(i)));
        h.step();
        shown.insert(h.state().editor.shown_id());
    }
    h.drop_at(at(moves));
    h.step();
    let missed: Vec<u64> = (0..=strokes as u64)
        .filter(|i| !shown.contains(i))
        .collect();
    assert!(
        missed.is_empty(),
        "{} snapshots never shown: {missed:?}",
        missed.len()
    );
    assert_eq!(h.state().editor.history().current_id(), strokes as u64);
    // Focused (as Tab reaches it), the slider steps one snapshot per arrow key, not one point
    // of its rail.
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "snapshot")
        .focus();
    h.step();
    key(&mut h, Modifiers::NONE, egui::Key::ArrowLeft);
    step_until(&mut h, "the step back", |a| {
        a.editor.history().current_id() == strokes as u64 - 1
    });
}
