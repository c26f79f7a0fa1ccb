//! The default viewer layout (a Rerun blueprint) sent with every recording.
//!
//! One tab shows an episode at a glance (camera, the occupancy and GA-score maps with the
//! frontiers, goal, path and agent drawn over them, the 3D world and the search plots); the
//! others hold every GAMap channel, the per-pixel scores with the patch pyramid, all the plots,
//! the episode's text (config, attributes, outcome) and, apart from the rest, the privileged
//! ground truth. Every entity path comes from [`paths`].

use crate::rerun;
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Grid, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use rerun::Boxes2D;

use crate::paths;

/// What the layout depends on: the scorer's name (for `scoring/<method>/`), the attribute
/// channels' path segments, and whether ground truth is recorded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LayoutSpec<'a> {
    /// The scoring method, as in [`paths::scoring`].
    pub method: &'a str,
    /// A second scoring method logged for comparison (`scorer = "both"`): its view of each
    /// attribute sits beside the first method's.
    pub compare_method: Option<&'a str>,
    /// One sanitised segment per attribute channel ([`paths::attribute_segments`]).
    pub segments: &'a [String],
    /// Whether `gt/` is recorded (its tab is left out otherwise).
    pub ground_truth: bool,
    /// Levels of the patch pyramid (`scoring/pyramid/level_<k>`, k < this).
    pub pyramid_levels: usize,
    /// Storeys with their own map tree (`map/storey_<k>`, k < this) so far; 0 for the
    /// one-storey agent, whose layout has no Storeys tab.
    pub storeys: usize,
}

/// `+ path` (the entity itself).
fn entity(path: &str) -> String {
    format!("+ {path}")
}

/// `+ path/**` (the entity and everything under it).
fn subtree(path: &str) -> String {
    format!("+ {path}/**")
}

/// The overlays drawn on every map view.
fn map_overlays() -> [String; 4] {
    [
        entity(paths::MAP_FRONTIERS),
        entity(paths::MAP_GOAL),
        entity(paths::MAP_PATH),
        entity(paths::MAP_AGENT),
    ]
}

/// Storey `k`'s GA score map with its obstacles and overlays, from its own tree.
fn storey_view(k: usize) -> Spatial2DView {
    let on = |p: &str| entity(&paths::on_storey(p, k));
    Spatial2DView::new(format!("Storey {k}: GA score map"))
        .with_origin(paths::map_storey(k))
        .with_contents([
            on(paths::MAP_EXPLORED),
            on(paths::MAP_GAMAP_MEAN),
            on(paths::MAP_OBSTACLE),
            on(paths::MAP_FRONTIERS),
            on(paths::MAP_GOAL),
            on(paths::MAP_PATH),
            on(paths::MAP_AGENT),
        ])
}

/// A map view: `layers` (bottom to top: their draw order is set by the recorder), then the
/// obstacles and the overlays.
fn map_view(name: &str, layers: &[&str]) -> Spatial2DView {
    let mut contents: Vec<String> = layers.iter().map(|p| entity(p)).collect();
    contents.push(entity(paths::MAP_OBSTACLE));
    contents.extend(map_overlays());
    Spatial2DView::new(name)
        .with_origin(paths::MAP)
        .with_contents(contents)
}

/// The picture saying what the map colours mean (the GA score's range and the map legend).
fn legend_view() -> Spatial2DView {
    Spatial2DView::new("What the map colours mean")
        .with_origin(paths::LEGEND_GA_SCORE)
        .with_contents([entity(paths::LEGEND_GA_SCORE)])
}

fn camera_view(name: &str, image: &str) -> Spatial2DView {
    Spatial2DView::new(name)
        .with_origin(paths::CAMERA)
        .with_contents([entity(image)])
}

/// The 3D world without the depth image: in 3D the viewer would draw it as a second point cloud
/// in the depth colours, over the points coloured by GA score.
fn world_view(name: &str, with_truth: bool) -> Spatial3DView {
    let mut contents = vec![subtree(paths::WORLD), format!("- {}", paths::DEPTH)];
    if with_truth {
        contents.push(entity(paths::GT_VIEW_POINTS));
    }
    Spatial3DView::new(name)
        .with_origin("/")
        .with_contents(contents)
}

fn plot(name: &str, entities: &[&str]) -> TimeSeriesView {
    TimeSeriesView::new(name).with_contents(entities.iter().map(|p| entity(p)))
}

fn text(name: &str, path: &str) -> TextDocumentView {
    TextDocumentView::new(name)
        .with_origin(path)
        .with_contents([entity(path)])
}

fn decisive_log() -> TextLogView {
    TextLogView::new("Decisive steps")
        .with_origin(paths::EPISODE_DECISIVE)
        .with_contents([entity(paths::EPISODE_DECISIVE)])
}

fn share_grid(views: Vec<ContainerLike>, name: &str) -> Grid {
    // Roughly square: 2 columns up to 4 views, 3 up to 9, then 4.
    let columns = match views.len() {
        0..=4 => 2,
        5..=9 => 3,
        _ => 4,
    };
    Grid::new(views).with_name(name).with_grid_columns(columns)
}

/// The default layout for a recording with these channels.
pub fn default_blueprint(spec: &LayoutSpec<'_>) -> Blueprint {
    let overview = Horizontal::new([
        Vertical::new([
            camera_view("Camera RGB", paths::RGB).into(),
            camera_view("Depth", paths::DEPTH).into(),
        ])
        .into(),
        Vertical::new([
            map_view("Occupancy, frontiers, goal, path", &[paths::MAP_EXPLORED]).into(),
            map_view(
                "GA score map",
                &[paths::MAP_EXPLORED, paths::MAP_GAMAP_MEAN],
            )
            .into(),
            legend_view().into(),
        ])
        .with_row_shares([1.0, 1.0, 0.45])
        .into(),
        Vertical::new([
            world_view("World", false).into(),
            // The decisive steps of a failure: points on this plot, lines in the log below.
            plot(
                "Distance to goal (m, privileged) and decisive steps",
                &[paths::PLOT_DISTANCE_TO_GOAL, paths::PLOT_DECISIVE],
            )
            .into(),
            plot("Best frontier value", &[paths::PLOT_BEST_FRONTIER]).into(),
            decisive_log().into(),
        ])
        .with_row_shares([2.0, 1.0, 1.0, 0.6])
        .into(),
    ])
    .with_name("Overview")
    .with_column_shares([1.0, 1.0, 1.0]);

    let mut maps: Vec<ContainerLike> = vec![
        legend_view().into(),
        map_view("Explored", &[paths::MAP_EXPLORED]).into(),
        map_view("FMM distance", &[paths::MAP_EXPLORED, paths::MAP_FMM]).into(),
        map_view(
            "GA score (mean)",
            &[paths::MAP_EXPLORED, paths::MAP_GAMAP_MEAN],
        )
        .into(),
    ];
    for segment in spec.segments {
        let channel = paths::map_gamap(segment);
        maps.push(
            map_view(
                &format!("GAMap: {segment}"),
                &[paths::MAP_EXPLORED, &channel],
            )
            .into(),
        );
    }

    // Per attribute: its score image under the patch outlines (the patch labels list every
    // channel, so they are hidden here); per level: the patches with their scores as labels.
    let mut scoring: Vec<ContainerLike> = vec![camera_view("Camera RGB", paths::RGB).into()];
    for segment in spec.segments {
        for method in std::iter::once(spec.method).chain(spec.compare_method) {
            let image = paths::scoring(method, segment);
            let mut contents = vec![entity(&image)];
            // The pyramid's boxes belong to the patch scores.
            if method == spec.method {
                contents.push(subtree(paths::SCORING_PYRAMID));
            }
            let mut view = Spatial2DView::new(format!("{method}: {segment}"))
                .with_origin(paths::SCORING)
                .with_contents(contents);
            for k in 0..spec.pyramid_levels {
                view = view.with_override(
                    paths::pyramid_level(k),
                    &Boxes2D::update_fields().with_show_labels(false),
                );
            }
            scoring.push(view.into());
        }
    }
    for method in std::iter::once(spec.method).chain(spec.compare_method) {
        let legend = paths::legend_scoring(method);
        scoring.push(
            Spatial2DView::new(format!("Colours of the {method} scores"))
                .with_origin(legend.as_str())
                .with_contents([entity(&legend)])
                .into(),
        );
    }
    for k in 0..spec.pyramid_levels {
        scoring.push(
            Spatial2DView::new(format!(
                "Pyramid level {k}: scores of {}",
                spec.segments.join(", ")
            ))
            .with_origin(paths::SCORING)
            .with_contents([entity(&paths::pyramid_level(k))])
            .into(),
        );
    }

    let plots = Grid::new([
        plot("Best frontier value", &[paths::PLOT_BEST_FRONTIER]).into(),
        plot(
            "Distance to goal (m, privileged)",
            &[paths::PLOT_DISTANCE_TO_GOAL],
        )
        .into(),
        plot("Storey", &[paths::PLOT_STOREY]).into(),
        plot(
            "Step and recording time (ms)",
            &[paths::PLOT_STEP_TIME, paths::PLOT_RECORD_TIME],
        )
        .into(),
    ])
    .with_name("Plots")
    .with_grid_columns(2);

    let episode = Horizontal::new([
        Vertical::new([
            text("Outcome", paths::EPISODE_OUTCOME).into(),
            decisive_log().into(),
        ])
        .into(),
        text("Attributes", paths::EPISODE_ATTRIBUTES).into(),
        text("Config", paths::EPISODE_CONFIG).into(),
    ])
    .with_name("Episode");

    let mut tabs: Vec<ContainerLike> = vec![overview.into(), share_grid(maps, "Maps").into()];
    if spec.storeys > 0 {
        // Each storey as the agent last left it (or now sees it); the other tabs show the
        // current storey, whichever it is at the time selected.
        let storeys = Horizontal::new(
            (0..spec.storeys)
                .map(|k| storey_view(k).into())
                .chain(std::iter::once(legend_view().into()))
                .collect::<Vec<ContainerLike>>(),
        )
        .with_column_shares(
            std::iter::repeat_n(1.0, spec.storeys)
                .chain(std::iter::once(0.5))
                .collect::<Vec<f32>>(),
        )
        .with_name("Storeys");
        tabs.push(storeys.into());
    }
    tabs.extend::<[ContainerLike; 4]>([
        share_grid(scoring, "Scoring").into(),
        world_view("World 3D", false).into(),
        plots.into(),
        episode.into(),
    ]);
    if spec.ground_truth {
        tabs.push(
            Horizontal::new([
                Spatial2DView::new("Instances (privileged)")
                    .with_origin(paths::GT_INSTANCE)
                    .with_contents([entity(paths::GT_INSTANCE)])
                    .into(),
                Spatial2DView::new("Parts (privileged)")
                    .with_origin(paths::GT_PART)
                    .with_contents([entity(paths::GT_PART)])
                    .into(),
                world_view("World with goal view points (privileged)", true).into(),
            ])
            .with_name("Ground truth")
            .into(),
        );
    }
    Blueprint::new(Tabs::new(tabs))
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            // Collapsed: the step slider and play controls, without the stream tree.
            TimePanel::new()
                .with_timeline(paths::STEP_TIMELINE)
                .with_state(PanelState::Collapsed),
        )
}
