//! The panel's layout at a laptop's 1280×800 and a desktop's 1920×1080 (egui_kittest, no GPU):
//! no widget runs past its column, its panel or the window, and no two overlap; fresh, and in
//! use (an eval's outcomes, a run's row, an A/B table).

use std::sync::Arc;

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use gamap::config::Config;
use gamap::eval::results::ResultsFile;
use gamap::eval::runner::run_episode;
use gamap::sim::episode::load_split;
use gamap::ui::{PanelOptions, PanelState, RecordTo};

fn panel(size: [f32; 2], eval_dir: Option<std::path::PathBuf>) -> Harness<'static, PanelState> {
    let state = PanelState::new(
        PanelOptions {
            config: Config::privileged_oracle(),
            split: "val-mini".into(),
            dataset: None,
            scenes: Default::default(),
            eval_dir,
            episode: Some("1000-0".into()),
            record: RecordTo::Off,
            open_at_decisive: false,
        },
        Arc::new(|| {}),
    )
    .expect("the panel starts");
    let mut h = Harness::builder()
        .with_size(size)
        .build_ui_state(|ui, s: &mut PanelState| s.ui(ui), state);
    h.run_ok();
    h
}

/// A widget the user reads or clicks, where the layout put it.
#[derive(Debug, Clone)]
struct Widget {
    what: String,
    rect: egui::Rect,
}

/// Every widget the user can see, with its bounds (text runs are their label's), and the
/// preview panel's resize handle (the one node of role Unknown with bounds: the boundary
/// between the form and the preview). Inside a vertically scrolled area (the node before a
/// scroll bar) widgets are cut to the bar's height, and those out of it
/// are hidden; the bars themselves float over content by egui's design and are left out.
fn widgets(h: &Harness<'_, PanelState>) -> (Vec<Widget>, Option<egui::Rect>) {
    use egui::accesskit::Role;
    fn rect_of(a: &egui_kittest::kittest::AccessKitNode<'_>) -> Option<egui::Rect> {
        a.bounding_box().map(|b| {
            egui::Rect::from_min_max(
                egui::pos2(b.x0 as f32, b.y0 as f32),
                egui::pos2(b.x1 as f32, b.y1 as f32),
            )
        })
    }
    fn walk(
        n: egui_kittest::Node<'_>,
        clip: egui::Rangef,
        out: &mut Vec<Widget>,
        handle: &mut Option<egui::Rect>,
    ) {
        let a = n.accesskit_node();
        if let Some(rect) = rect_of(&a) {
            match a.role() {
                Role::TextRun | Role::ScrollBar => {}
                Role::Unknown => *handle = Some(rect),
                role => {
                    let y = rect.y_range().intersection(clip);
                    if y.span() > 0.0 {
                        out.push(Widget {
                            what: format!(
                                "{role:?} {:?}",
                                a.label().or_else(|| a.value()).unwrap_or_default()
                            ),
                            rect: egui::Rect::from_x_y_ranges(rect.x_range(), y),
                        });
                    }
                }
            }
        }
        // A scroll area's content is the node just before its bar.
        let children: Vec<_> = n.children().collect();
        for (i, c) in children.iter().enumerate() {
            let bar = children.get(i + 1).and_then(|next| {
                let na = next.accesskit_node();
                (na.role() == Role::ScrollBar)
                    .then(|| rect_of(&na))
                    .flatten()
                    .filter(|bar| bar.height() > bar.width())
            });
            let clip = bar.map_or(clip, |bar| clip.intersection(bar.y_range()));
            walk(*c, clip, out, handle);
        }
    }
    let mut out = Vec::new();
    let mut handle = None;
    walk(h.root(), egui::Rangef::EVERYTHING, &mut out, &mut handle);
    (out, handle)
}

/// The form's two columns and the preview beside them: nothing runs past its column or
/// panel, or out of the window sideways, and no two widgets overlap.
fn check_layout(h: &Harness<'_, PanelState>, size: [f32; 2]) {
    let (widgets, handle) = widgets(h);
    let handle = handle.expect("the preview panel's resize handle");
    let second_column = widgets
        .iter()
        .find(|w| w.what == "Button \"Episodes\"")
        .expect("the Episodes header")
        .rect
        .min
        .x;
    // A column's content starts a header's indent (8 points) right of the column's edge.
    let column_edge = second_column - 8.0;
    let [width, _] = size;
    let mut problems = Vec::new();
    for w in &widgets {
        let r = w.rect;
        // Above the panels (title, status, note) the whole width is the line's.
        let limit = if r.min.x >= handle.max.x || r.max.y <= handle.min.y {
            width
        } else if r.min.x >= column_edge {
            handle.min.x
        } else {
            column_edge
        };
        if r.min.x < 0.0 || r.max.x > limit + 0.5 {
            problems.push(format!(
                "{} at x {:.0}..{:.0} runs past {limit:.0}",
                w.what, r.min.x, r.max.x
            ));
        }
    }
    for (i, a) in widgets.iter().enumerate() {
        for b in &widgets[i + 1..] {
            let overlap = a.rect.intersect(b.rect);
            if overlap.is_positive() && overlap.area() > 1.0 {
                problems.push(format!(
                    "{} ({:?}) and {} ({:?}) overlap",
                    a.what, a.rect, b.what, b.rect
                ));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "at {}×{}: {problems:#?}",
        size[0],
        size[1]
    );
}

#[test]
fn the_panel_fits_a_1280_by_800_laptop_screen() {
    check_layout(&panel([1280.0, 800.0], None), [1280.0, 800.0]);
}

#[test]
fn the_panel_fits_a_1920_by_1080_screen() {
    check_layout(&panel([1920.0, 1080.0], None), [1920.0, 1080.0]);
}

/// The panel as a user leaves it after a session: an eval folder's outcomes in the episode
/// list, a run's row and an A/B table of two episodes (the widest rows there are).
fn used_panel(size: [f32; 2]) -> Harness<'static, PanelState> {
    let set = load_split("val-mini").expect("val-mini is committed");
    let baseline = Config::privileged_oracle();
    let eval = std::env::temp_dir().join(format!(
        "gamap-ui-layout-{}-{}",
        std::process::id(),
        size[0]
    ));
    std::fs::remove_dir_all(&eval).ok();
    std::fs::create_dir_all(&eval).expect("a temp folder");
    std::fs::write(eval.join("config.toml"), baseline.to_toml()).expect("written");
    let results = ResultsFile::open(&eval).expect("an eval folder");
    for e in set.episodes.iter().take(2) {
        let r = run_episode(&baseline, &set, e, None).expect("runs").record;
        results.append(&r).expect("appended");
    }
    let mut h = panel(size, Some(eval));
    h.get_by_label("L = 1").click();
    h.state_mut().runs.ab_count = 2;
    h.run_ok();
    h.get_by_label("Run A/B").click();
    h.run_ok();
    h.state_mut().wait_idle();
    h.run_ok();
    h.get_by_label("Run").click();
    h.run_ok();
    h.state_mut().wait_idle();
    h.run_ok();
    assert_eq!(
        h.state().runs.ab_lines().len(),
        2,
        "the A/B table has its rows"
    );
    h
}

#[test]
fn the_panel_in_use_fits_both_screens() {
    for size in [[1280.0, 800.0], [1920.0, 1080.0]] {
        check_layout(&used_panel(size), size);
    }
}
