//! The egui drawing of a [`PanelState`] and the eframe window of `gamap ui`.
//!
//! Every widget that tests reach has a unique AccessKit label: buttons by their text, text
//! fields through `labelled_by` their row label ("affordance 1", "geometric 2", ...).

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, RichText};

use crate::attrs::provenance_label;
use crate::error::PanelError;
use crate::preview::{FrameChoice, Picture, PreviewView};
use crate::state::{OutcomeFilter, PanelOptions, PanelState, Side};
use gamap_agent::config::{DetectorKind, Method};
use gamap_agent::mapping::TemporalFusion;
use gamap_eval::failure::FailureType;
use gamap_perception::attributes::AttributeSource;
use gamap_perception::perception::{LevelAggregation, PerceptionBackend, ScoreScale, ScorerKind};
use gamap_task::task::Category;
use gamap_viz::pictures::scale_color;

const ERROR: Color32 = Color32::from_rgb(0xE0, 0x40, 0x40);

/// Which list an attribute row belongs to.
#[derive(Clone, Copy)]
enum Kind {
    Affordance,
    Geometric,
}

enum RowEdit {
    Up(Kind, usize),
    Down(Kind, usize),
    Remove(Kind, usize),
    Add(Kind),
    Text(Kind, usize, String),
}

impl PanelState {
    /// Draws the whole panel (and takes in background reports first).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        self.poll();
        ui.heading("gamap panel");
        ui.label(format!("status: {}", self.status_line()));
        if !self.message.is_empty() {
            ui.label(format!("note: {}", self.message));
        }
        ui.separator();
        // The preview in a panel of its own on the right, beside the attribute editor: an edit
        // on the left is seen on the right, and maps arriving there never move the form's
        // widgets.
        let preview_width = (ui.available_width() * 0.42).max(400.0);
        egui::Panel::right("gamap preview panel")
            .resizable(true)
            .default_size(preview_width)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("preview scroll")
                    .auto_shrink([false, false])
                    .show(ui, |ui| self.preview_ui(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| {
            egui::ScrollArea::vertical()
                .auto_shrink([false, false])
                .show(ui, |ui| {
                    ui.columns(2, |cols| {
                        self.attributes_ui(&mut cols[0]);
                        self.method_ui(&mut cols[0]);
                        self.files_ui(&mut cols[0]);
                        self.episodes_ui(&mut cols[1]);
                        self.runs_ui(&mut cols[1]);
                        self.ab_ui(&mut cols[1]);
                    });
                });
        });
        // Keep the status line moving while a run goes (the worker also wakes the window).
        if self.runs.busy() || self.attributes.llm_busy() || self.preview.pending() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(100));
        }
    }

    fn attributes_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Attributes")
            .default_open(true)
            .show(ui, |ui| {
                let mut target = self.attributes.target;
                egui::ComboBox::from_label("target")
                    .selected_text(target.name())
                    .show_ui(ui, |ui| {
                        for c in Category::GOALS {
                            ui.selectable_value(&mut target, c, c.name());
                        }
                    });
                if target != self.attributes.target {
                    self.attributes.target = target;
                    self.ensure_set(target);
                }
                let mut edits = Vec::new();
                if let Some(set) = self.attributes.current_set().cloned() {
                    ui.label(format!("provenance: {}", provenance_label(&set.provenance)));
                    for (kind, title, list) in [
                        (Kind::Affordance, "affordance", &set.affordances),
                        (Kind::Geometric, "geometric", &set.geometric),
                    ] {
                        ui.label(RichText::new(format!("{title} attributes")).strong());
                        for (i, entry) in list.iter().enumerate() {
                            ui.horizontal_wrapped(|ui| {
                                let label = ui.label(format!("{title} {}", i + 1));
                                let mut text = entry.clone();
                                let r = ui
                                    .add(egui::TextEdit::singleline(&mut text).desired_width(160.0))
                                    .labelled_by(label.id);
                                if r.changed() {
                                    edits.push(RowEdit::Text(kind, i, text));
                                }
                                if ui.small_button("⬆").clicked() {
                                    edits.push(RowEdit::Up(kind, i));
                                }
                                if ui.small_button("⬇").clicked() {
                                    edits.push(RowEdit::Down(kind, i));
                                }
                                if ui.small_button("✖").clicked() {
                                    edits.push(RowEdit::Remove(kind, i));
                                }
                            });
                        }
                        if ui.button(format!("Add {title} attribute")).clicked() {
                            edits.push(RowEdit::Add(kind));
                        }
                    }
                } else {
                    ui.colored_label(
                        ERROR,
                        "no attribute set for this target (see the note above)",
                    );
                }
                for edit in edits {
                    self.edit_set(|s| apply_row_edit(s, edit));
                }
                ui.horizontal_wrapped(|ui| {
                    let busy = self.attributes.llm_busy();
                    if ui
                        .add_enabled(!busy, egui::Button::new("Ask the LLM again"))
                        .clicked()
                    {
                        self.ask_llm();
                    }
                    if busy {
                        ui.spinner();
                        ui.label(format!("asking {} …", self.config.llm.base_url));
                    }
                    if ui.button("Reset to cached set").clicked() {
                        self.reset_set();
                    }
                });
                if let Some(e) = &self.attributes.llm_error {
                    ui.colored_label(ERROR, format!("LLM error: {e}"));
                }
                let llm_before = (
                    self.config.attributes.source,
                    self.config.llm.base_url.clone(),
                    self.config.llm.model.clone(),
                );
                ui.horizontal_wrapped(|ui| {
                    ui.label("source");
                    ui.radio_value(
                        &mut self.config.attributes.source,
                        AttributeSource::Curated,
                        "curated lists",
                    );
                    ui.radio_value(
                        &mut self.config.attributes.source,
                        AttributeSource::Llm,
                        "LLM (cached)",
                    );
                });
                labelled_text(ui, "LLM base URL", &mut self.config.llm.base_url);
                labelled_text(ui, "LLM model", &mut self.config.llm.model);
                if llm_before
                    != (
                        self.config.attributes.source,
                        self.config.llm.base_url.clone(),
                        self.config.llm.model.clone(),
                    )
                {
                    self.refresh_sets();
                }
                let prompts_before = self.attributes.prompts.clone();
                egui::CollapsingHeader::new("Prompt templates").show(ui, |ui| {
                    for (name, text) in [
                        ("system prompt", &mut self.attributes.prompts.system),
                        ("affordance prompt", &mut self.attributes.prompts.affordance),
                        ("geometric prompt", &mut self.attributes.prompts.geometric),
                    ] {
                        let label = ui.label(name);
                        ui.add(egui::TextEdit::multiline(text).desired_rows(3))
                            .labelled_by(label.id);
                    }
                    ui.label("placeholders: {target}, {n}; saved beside the config on Save config");
                });
                if self.attributes.prompts != prompts_before {
                    self.prompts_edited();
                }
            });
    }

    fn method_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Method")
            .default_open(true)
            .show(ui, |ui| {
                let edited = self.attributes.current_set().is_some_and(|s| {
                    s.provenance == gamap_perception::attributes::Provenance::Edited
                });
                let (mut n_a, mut n_g) = (
                    self.config.attributes.affordances,
                    self.config.attributes.geometric,
                );
                ui.horizontal_wrapped(|ui| {
                    ui.label("N_a");
                    ui.add(
                        egui::DragValue::new(&mut n_a).range(knob_range("attributes.affordances")),
                    );
                    ui.label("N_g");
                    ui.add(
                        egui::DragValue::new(&mut n_g).range(knob_range("attributes.geometric")),
                    );
                    if edited {
                        ui.label("(an edited set keeps its own lists)");
                    }
                });
                self.set_counts(n_a, n_g);
                let p = &mut self.config.perception;
                ui.horizontal_wrapped(|ui| {
                    ui.label("levels");
                    for l in 1..=4 {
                        ui.radio_value(&mut p.levels, l, format!("L = {l}"));
                    }
                });
                ui.horizontal_wrapped(|ui| {
                    ui.label("level aggregation");
                    ui.radio_value(
                        &mut p.level_aggregation,
                        LevelAggregation::Average,
                        "level average",
                    );
                    ui.radio_value(&mut p.level_aggregation, LevelAggregation::Max, "level max");
                });
                ui.horizontal_wrapped(|ui| {
                    ui.label("scorer");
                    ui.radio_value(&mut p.scorer, ScorerKind::Patch, "patch");
                    ui.radio_value(&mut p.scorer, ScorerKind::Gradient, "gradient");
                    ui.radio_value(&mut p.scorer, ScorerKind::Both, "both");
                });
                ui.horizontal_wrapped(|ui| {
                    ui.label("perception");
                    ui.radio_value(
                        &mut p.backend,
                        PerceptionBackend::Oracle,
                        "oracle (privileged)",
                    );
                    ui.radio_value(&mut p.backend, PerceptionBackend::Clip, "clip");
                });
                labelled_text(ui, "model", &mut p.model);
                let fusion = &mut self.config.mapping.fusion;
                ui.horizontal_wrapped(|ui| {
                    ui.label("temporal fusion");
                    ui.radio_value(fusion, TemporalFusion::Max, "fusion max");
                    ui.radio_value(fusion, TemporalFusion::Average, "fusion average");
                    ui.radio_value(fusion, TemporalFusion::Replacement, "fusion replacement");
                });
                let method = &mut self.config.policy.method;
                egui::ComboBox::from_label("policy")
                    .selected_text(method.name())
                    .show_ui(ui, |ui| {
                        for &m in Method::ALL {
                            ui.selectable_value(method, m, m.name());
                        }
                    });
                let d = &mut self.config.detector.kind;
                ui.horizontal_wrapped(|ui| {
                    ui.label("detector");
                    ui.radio_value(d, DetectorKind::Oracle, "oracle detector (privileged)");
                    ui.radio_value(d, DetectorKind::ZeroShot, "zero-shot detector");
                });
                ui.horizontal_wrapped(|ui| {
                    ui.label("seed");
                    ui.add(egui::DragValue::new(&mut self.config.seed));
                });
                ui.label(format!("config hash {}", self.effective_config().hash()));
            });
    }

    fn files_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Files")
            .default_open(true)
            .show(ui, |ui| {
                labelled_text(ui, "config file", &mut self.config_path);
                ui.horizontal_wrapped(|ui| {
                    let path = PathBuf::from(&self.config_path);
                    if ui.button("Save config").clicked() {
                        self.report(|s| s.save_config(&path));
                    }
                    if ui.button("Load config").clicked() {
                        self.report(|s| s.load_config(&path));
                    }
                });
                labelled_text(ui, "attribute set file", &mut self.attributes.path);
                ui.horizontal_wrapped(|ui| {
                    let path = PathBuf::from(&self.attributes.path);
                    if ui.button("Save attribute set").clicked() {
                        self.report(|s| s.save_attributes(&path));
                    }
                    if ui.button("Load attribute set").clicked() {
                        self.report(|s| s.load_attributes(&path));
                    }
                });
            });
    }

    fn episodes_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Episodes")
            .default_open(true)
            .show(ui, |ui| {
                let mut split = self.episodes.split.clone();
                ui.horizontal_wrapped(|ui| {
                    let label = ui.label("split");
                    ui.add(egui::TextEdit::singleline(&mut split).desired_width(120.0))
                        .labelled_by(label.id);
                    if ui.button("Load split").clicked() {
                        self.report(|s| s.load_split(&split));
                    }
                });
                ui.horizontal_wrapped(|ui| {
                    let label = ui.label("eval folder");
                    ui.add(
                        egui::TextEdit::singleline(&mut self.episodes.eval_path)
                            .desired_width(180.0),
                    )
                    .labelled_by(label.id);
                    if ui.button("Load eval results").clicked() {
                        let dir = PathBuf::from(&self.episodes.eval_path);
                        self.report(|s| s.load_eval(&dir));
                    }
                });
                ui.horizontal_wrapped(|ui| {
                    ui.label("outcome");
                    let o = &mut self.episodes.filter.outcome;
                    ui.radio_value(o, OutcomeFilter::All, "all");
                    ui.radio_value(o, OutcomeFilter::Succeeded, "succeeded");
                    ui.radio_value(o, OutcomeFilter::Failed, "failed");
                });
                ui.horizontal_wrapped(|ui| {
                    let f = &mut self.episodes.filter.failure;
                    egui::ComboBox::from_label("failure type")
                        .selected_text(f.map_or("any", |f| f.name()))
                        .show_ui(ui, |ui| {
                            ui.selectable_value(f, None, "any");
                            for kind in FailureType::ALL {
                                ui.selectable_value(f, Some(kind), kind.name());
                            }
                        });
                });
                let rows: Vec<(String, String)> = self
                    .episodes
                    .filtered()
                    .iter()
                    .map(|e| {
                        let eval =
                            self.episodes
                                .eval_record(&e.episode_id)
                                .map_or(String::new(), |r| {
                                    if r.metrics.success {
                                        " — eval: success".into()
                                    } else {
                                        format!(
                                            " — eval: failed ({})",
                                            r.failure.map_or("unknown", |f| f.name())
                                        )
                                    }
                                });
                        (
                            e.episode_id.clone(),
                            format!("{} {}{eval}", e.episode_id, e.object_category),
                        )
                    })
                    .collect();
                ui.label(format!("{} episodes", rows.len()));
                let mut clicked = None;
                egui::ScrollArea::vertical()
                    .id_salt("episode list")
                    .max_height(180.0)
                    .show(ui, |ui| {
                        for (id, text) in &rows {
                            let on = self.episodes.selected.as_deref() == Some(id.as_str());
                            if ui.selectable_label(on, text.as_str()).clicked() {
                                clicked = Some(id.clone());
                            }
                        }
                    });
                if let Some(id) = clicked {
                    self.select(&id);
                }
                let decisive = self
                    .episodes
                    .selected
                    .as_deref()
                    .and_then(|id| self.episodes.eval_record(id))
                    .map(|r| r.decisive.clone())
                    .unwrap_or_default();
                if !decisive.is_empty() {
                    let text: Vec<String> = decisive
                        .iter()
                        .map(|d| format!("step {}: {}", d.step, d.kind.describe()))
                        .collect();
                    ui.label(format!("decisive: {}", text.join("; ")));
                    if ui.button("Open at decisive step").clicked() {
                        self.report(|s| s.open_at_decisive().map(|_| ()));
                    }
                }
            });
    }

    fn runs_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Runs")
            .default_open(true)
            .show(ui, |ui| {
                ui.label(format!(
                    "episode: {}",
                    self.episodes
                        .selected
                        .as_deref()
                        .unwrap_or("(none selected)")
                ));
                ui.horizontal_wrapped(|ui| {
                    if ui.button("Run").clicked() {
                        self.report(|s| s.run_selected().map(|_| ()));
                    }
                    if self.runs.paused() {
                        if ui.button("Resume").clicked() {
                            self.runs.resume();
                        }
                    } else if ui.button("Pause").clicked() {
                        self.runs.pause();
                    }
                    if ui.button("Step").clicked() {
                        self.report(PanelState::step);
                    }
                    if ui.button("Re-run from start").clicked() {
                        self.report(|s| s.rerun().map(|_| ()));
                    }
                    if ui.button("Cancel").clicked() {
                        self.runs.cancel();
                    }
                });
                ui.label(RichText::new("runs (newest first)").strong());
                for row in self.runs.rows.iter().rev().take(20) {
                    let side = match row.side {
                        Side::Single => "",
                        Side::Before => "A ",
                        Side::After => "B ",
                        Side::Replay => "replay ",
                    };
                    ui.label(format!("{side}{}", row.outcome_text()));
                    ui.label(
                        RichText::new(format!(
                            "   recording {} · channels [{}]{}",
                            row.recording_name,
                            row.channels.join(", "),
                            row.recording
                                .as_ref()
                                .map_or(String::new(), |r| format!(", file {r}"))
                        ))
                        .small(),
                    );
                }
            });
    }

    fn ab_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("A/B")
            .default_open(true)
            .show(ui, |ui| {
                ui.label(format!(
                    "A = baseline config {} · B = edited config {}",
                    self.baseline.hash(),
                    self.effective_config().hash()
                ));
                ui.horizontal_wrapped(|ui| {
                    if ui.button("Set A = current config").clicked() {
                        self.set_baseline();
                    }
                    ui.label("episodes");
                    ui.add(egui::DragValue::new(&mut self.runs.ab_count).range(1..=20));
                    if ui.button("Run A/B").clicked() {
                        self.report(PanelState::run_ab);
                    }
                });
                // A and B in one cell ("A / B"): nine columns did not fit a laptop's half
                // column.
                egui::Grid::new("ab table").striped(true).show(ui, |ui| {
                    for h in ["episode", "success", "SPL", "steps", "failure"] {
                        ui.label(RichText::new(h).strong());
                    }
                    ui.end_row();
                    ui.label("");
                    for _ in 0..4 {
                        ui.label("A / B");
                    }
                    ui.end_row();
                    for line in self.runs.ab_lines() {
                        ui.label(&line.episode_id);
                        for pair in [&line.success, &line.spl, &line.steps, &line.failure] {
                            ui.label(format!("{} / {}", pair[0], pair[1]));
                        }
                        ui.end_row();
                    }
                });
            });
    }

    fn preview_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new("Preview")
            .default_open(true)
            .show(ui, |ui| {
                self.preview_frame_controls(ui);
                ui.horizontal_wrapped(|ui| {
                    if ui.button("Run from here").clicked() {
                        self.report(|s| s.run_from_preview().map(|_| ()));
                    }
                    if self.preview.pinned.is_some() {
                        if ui.button("Clear compare").clicked() {
                            self.preview.unpin();
                        }
                    } else if ui
                        .add_enabled(self.preview.view.is_some(), egui::Button::new("Compare"))
                        .on_hover_text("keep these maps; the next edits show beside them")
                        .clicked()
                    {
                        self.preview.pin();
                    }
                    if let Some(w) = &self.preview.waiting {
                        ui.spinner();
                        ui.label(w.as_str());
                    } else if self.preview.pending() {
                        ui.spinner();
                        ui.label("re-scoring …");
                    }
                });
                if self.config.perception.backend == gamap_perception::perception::PerceptionBackend::Oracle {
                    ui.label(format!(
                        "the oracle perception reads ground truth and has nothing to tune; the preview scores with the CLIP model '{}'",
                        self.config.perception.model
                    ));
                }
                if let Some(e) = &self.preview.error {
                    ui.colored_label(ERROR, format!("preview: {e}"));
                }
                let Some(view) = self.preview.view.clone() else {
                    return;
                };
                let t = view.timings;
                ui.label(format!(
                    "{} · target {} · L = {}, level {}, scorer {} · re-scored in {:.0} ms from the edit (frame {:.0} ms, scoring {:.0} ms, pictures {:.0} ms)",
                    view.label,
                    view.scoring.target,
                    view.scoring.perception.levels,
                    view.scoring.perception.level_aggregation.name(),
                    view.scoring.perception.scorer.name(),
                    t.edit_to_maps_s * 1e3,
                    t.frame_s * 1e3,
                    t.score_s * 1e3,
                    t.pictures_s * 1e3,
                ));
                let textures = view_textures(ui.ctx(), "live", &view);
                let half = ((ui.available_width() - 16.0) / 2.0).clamp(160.0, 280.0);
                ui.vertical(|ui| {
                    ui.label("frame");
                    image(ui, &textures.frame, half);
                });
                let storeys = view.storeys();
                let shown = self
                    .preview
                    .storey_shown
                    .filter(|k| storeys.contains(k))
                    .unwrap_or(view.storey);
                let map = if shown == view.storey {
                    textures.ga_map.as_ref()
                } else {
                    textures.other_storeys.iter().find(|(k, _)| *k == shown).map(|(_, t)| t)
                };
                if let Some(map) = map {
                    if storeys.len() > 1 {
                        ui.horizontal_wrapped(|ui| {
                            ui.label("storey:");
                            for &k in &storeys {
                                let name = if k == view.storey {
                                    format!("{k} (the agent's)")
                                } else {
                                    k.to_string()
                                };
                                if ui.selectable_label(k == shown, name).clicked() {
                                    self.preview.storey_shown = (k != view.storey).then_some(k);
                                }
                            }
                        });
                    }
                    ui.label(if shown == view.storey {
                        "GA map as of this step: the fused score with the colour bar and legend, each channel below (the demo's gamap.png)".to_string()
                    } else {
                        format!("GA map of storey {shown} as the agent last left it")
                    });
                    // The figure at its own size where it fits, else scaled to the column.
                    let [w, h] = map.size();
                    let fit = ((ui.available_width() - 12.0) / w.max(1) as f32).min(1.0);
                    ui.add(egui::Image::new((
                        map.id(),
                        egui::vec2(w as f32 * fit, h as f32 * fit),
                    )));
                }
                let pinned = self.preview.pinned.clone();
                let before = pinned.as_ref().map(|p| (p, view_textures(ui.ctx(), "pinned", p)));
                for (k, scorer) in view.scorers.iter().enumerate() {
                    if let Some((p, tex)) = &before
                        && let Some(old) = p.scorers.iter().find(|s| s.scorer == scorer.scorer)
                        && let Some(heat) = tex.heat.get(p.scorers.iter().position(|s| s.scorer == scorer.scorer).unwrap_or(0))
                    {
                        ui.label(RichText::new(format!("{} before (pinned: {})", old.scorer, p.label)).strong());
                        heat_row(ui, &p.channels, &old.max, heat);
                    }
                    let title = if before.is_some() {
                        format!("{} now", scorer.scorer)
                    } else {
                        scorer.scorer.clone()
                    };
                    ui.label(RichText::new(title).strong());
                    heat_row(ui, &view.channels, &scorer.max, &textures.heat[k]);
                    scale_bar(ui, &scorer.scale);
                    if let Some(levels) = &scorer.pyramid {
                        pyramid_ui(ui, &view.channels, levels, &scorer.scale);
                    }
                }
            });
    }

    fn preview_frame_controls(&mut self, ui: &mut egui::Ui) {
        let choice = self.preview_choice();
        ui.horizontal_wrapped(|ui| {
            ui.label("frame:");
            let start =
                matches!(choice, Some(FrameChoice::Start { .. })) && self.preview.choice.is_none();
            if ui
                .selectable_label(start, "start view of the selected episode")
                .clicked()
            {
                self.preview_start_view();
            }
        });
        let runs: Vec<(u64, String, usize)> = self
            .runs
            .rows
            .iter()
            .rev()
            .filter(|r| !r.steps.is_empty())
            .map(|r| {
                (
                    r.id,
                    format!("run {} ({})", r.id, r.episode_id),
                    r.steps.len(),
                )
            })
            .collect();
        if !runs.is_empty() {
            let (mut run_id, mut step) = match choice {
                Some(FrameChoice::Step { run_id, step }) => (run_id, step),
                _ => (runs[0].0, 0),
            };
            let on_step = matches!(choice, Some(FrameChoice::Step { .. }));
            ui.horizontal_wrapped(|ui| {
                // Only the user's input changes the choice: a replay on its way to a step it has
                // not reached yet keeps that step chosen.
                let mut changed = false;
                egui::ComboBox::from_label("preview run")
                    .selected_text(
                        runs.iter()
                            .find(|r| r.0 == run_id)
                            .map_or(format!("run {run_id}"), |r| r.1.clone()),
                    )
                    .show_ui(ui, |ui| {
                        for (id, text, _) in &runs {
                            changed |= ui
                                .selectable_value(&mut run_id, *id, text.as_str())
                                .changed();
                        }
                    });
                let kept = runs
                    .iter()
                    .find(|r| r.0 == run_id)
                    .map_or(0, |r| r.2.saturating_sub(1));
                if changed {
                    step = step.min(kept);
                }
                if ui.button("previous step").clicked() {
                    step = step.saturating_sub(1).min(kept);
                    changed = true;
                }
                let top = kept.max(step);
                changed |= ui
                    .add(egui::Slider::new(&mut step, 0..=top).text("step"))
                    .changed();
                if ui.button("next step").clicked() {
                    step = (step + 1).min(kept);
                    changed = true;
                }
                let show = !on_step && ui.button("show this step").clicked();
                if changed || show {
                    self.preview_step(run_id, step);
                }
            });
        }
        ui.horizontal_wrapped(|ui| {
            let label = ui.label("image file");
            ui.add(egui::TextEdit::singleline(&mut self.preview.file_path).desired_width(260.0))
                .labelled_by(label.id);
            if ui.button("Preview image").clicked() {
                let path = PathBuf::from(self.preview.file_path.trim());
                self.preview_file(&path);
            }
        });
    }

    fn report(&mut self, action: impl FnOnce(&mut Self) -> Result<(), PanelError>) {
        if let Err(e) = action(self) {
            self.message = e.to_string();
        }
    }
}

fn apply_row_edit(set: &mut gamap_perception::attributes::AttributeSet, edit: RowEdit) {
    fn list(set: &mut gamap_perception::attributes::AttributeSet, kind: Kind) -> &mut Vec<String> {
        match kind {
            Kind::Affordance => &mut set.affordances,
            Kind::Geometric => &mut set.geometric,
        }
    }
    match edit {
        RowEdit::Text(k, i, text) => {
            if let Some(e) = list(set, k).get_mut(i) {
                *e = text;
            }
        }
        RowEdit::Up(k, i) if i > 0 => list(set, k).swap(i - 1, i),
        RowEdit::Down(k, i) => {
            let l = list(set, k);
            if i + 1 < l.len() {
                l.swap(i, i + 1);
            }
        }
        RowEdit::Remove(k, i) => {
            let l = list(set, k);
            if i < l.len() {
                l.remove(i);
            }
        }
        RowEdit::Add(k) => list(set, k).push("new attribute".into()),
        RowEdit::Up(..) => {}
    }
}

/// The egui textures of one preview (made once per result, kept in egui's memory).
struct ViewTextures {
    generation: u64,
    frame: egui::TextureHandle,
    ga_map: Option<egui::TextureHandle>,
    /// The other storeys' GA maps, by storey.
    other_storeys: Vec<(usize, egui::TextureHandle)>,
    /// `heat[scorer][channel]`.
    heat: Vec<Vec<egui::TextureHandle>>,
}

fn texture(ctx: &egui::Context, name: String, p: &Picture) -> egui::TextureHandle {
    let image = egui::ColorImage::from_rgb([p.width, p.height], &p.rgb);
    ctx.load_texture(name, image, egui::TextureOptions::NEAREST)
}

fn view_textures(ctx: &egui::Context, slot: &str, view: &PreviewView) -> Arc<ViewTextures> {
    let id = egui::Id::new(("gamap preview textures", slot));
    let cached: Option<Arc<ViewTextures>> = ctx.data(|d| d.get_temp(id));
    if let Some(t) = cached.filter(|t| t.generation == view.generation) {
        return t;
    }
    let textures = Arc::new(ViewTextures {
        generation: view.generation,
        frame: texture(ctx, format!("preview {slot} frame"), &view.frame),
        ga_map: view
            .ga_map
            .as_ref()
            .map(|m| texture(ctx, format!("preview {slot} GA map"), m)),
        other_storeys: view
            .other_storeys
            .iter()
            .map(|(k, m)| {
                (
                    *k,
                    texture(ctx, format!("preview {slot} GA map storey {k}"), m),
                )
            })
            .collect(),
        heat: view
            .scorers
            .iter()
            .map(|s| {
                s.heat
                    .iter()
                    .enumerate()
                    .map(|(c, p)| texture(ctx, format!("preview {slot} {} {c}", s.scorer), p))
                    .collect()
            })
            .collect(),
    });
    ctx.data_mut(|d| d.insert_temp(id, Arc::clone(&textures)));
    textures
}

/// A texture `width` points wide, its aspect kept.
fn image(ui: &mut egui::Ui, texture: &egui::TextureHandle, width: f32) {
    let [w, h] = texture.size();
    let height = width * h as f32 / w.max(1) as f32;
    ui.add(egui::Image::new((texture.id(), egui::vec2(width, height))));
}

/// The colour scale of the heat maps above it: a viridis strip from the scale's low to its
/// high end, with both values and where the range comes from (as the recordings' legend).
fn scale_bar(ui: &mut egui::Ui, scale: &ScoreScale) {
    ui.horizontal(|ui| {
        ui.label(RichText::new(format!("{:.2}", scale.lo)).small());
        let (rect, _) = ui.allocate_exact_size(egui::vec2(160.0, 10.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        let steps = 32;
        for k in 0..steps {
            let t = k as f32 / (steps - 1) as f32;
            let [r, g, b] = gamap_viz::colour::viridis(t);
            let x0 = rect.min.x + rect.width() * k as f32 / steps as f32;
            let cell = egui::Rect::from_min_max(
                egui::pos2(x0, rect.min.y),
                egui::pos2(x0 + rect.width() / steps as f32 + 0.5, rect.max.y),
            );
            painter.rect_filled(cell, 0.0, Color32::from_rgb(r, g, b));
        }
        ui.label(RichText::new(format!("{:.2}", scale.hi)).small());
    });
    // On a line of its own: a wrapped label's box would span the row above.
    ui.label(RichText::new(format!("score, clamped; grey: no score ({})", scale.source)).small());
}

/// One heat map per channel, each under its phrase and highest score, as wide as the row
/// allows.
fn heat_row(ui: &mut egui::Ui, channels: &[String], max: &[f32], heat: &[egui::TextureHandle]) {
    let n = heat.len().max(1) as f32;
    let gap = ui.spacing().item_spacing.x;
    // A few points spare for the scroll bar.
    let width = ((ui.available_width() - 12.0 - gap * (n - 1.0)) / n).clamp(110.0, 320.0);
    ui.horizontal_wrapped(|ui| {
        for (c, tex) in heat.iter().enumerate() {
            ui.vertical(|ui| {
                ui.set_max_width(width);
                ui.label(
                    RichText::new(format!(
                        "{} (max {:.2})",
                        channels.get(c).map_or("?", String::as_str),
                        max.get(c).copied().unwrap_or(f32::NAN)
                    ))
                    .small(),
                );
                let [w, h] = tex.size();
                let size = egui::vec2(width, width * h as f32 / w.max(1) as f32);
                ui.add(egui::Image::new((tex.id(), size)));
            });
        }
    });
}

/// The patch pyramid of one channel (picked in a combo box), level by level, each patch in its
/// score's colour with the score written on it.
fn pyramid_ui(
    ui: &mut egui::Ui,
    channels: &[String],
    levels: &[Vec<Vec<f32>>],
    scale: &ScoreScale,
) {
    let id = egui::Id::new("gamap preview pyramid channel");
    let mut channel: usize = ui.ctx().data(|d| d.get_temp(id)).unwrap_or(0);
    channel = channel.min(channels.len().saturating_sub(1));
    ui.horizontal_wrapped(|ui| {
        ui.label("patch pyramid of");
        egui::ComboBox::from_id_salt("pyramid channel")
            .selected_text(channels.get(channel).map_or("?", String::as_str))
            .show_ui(ui, |ui| {
                for (c, name) in channels.iter().enumerate() {
                    ui.selectable_value(&mut channel, c, name.as_str());
                }
            });
    });
    ui.ctx().data_mut(|d| d.insert_temp(id, channel));
    let gap = ui.spacing().item_spacing.x;
    let width = ((ui.available_width() - 12.0 - gap * (levels.len() as f32 - 1.0))
        / levels.len().max(1) as f32)
        .clamp(120.0, 240.0);
    ui.horizontal_wrapped(|ui| {
        for (k, level) in levels.iter().enumerate() {
            let n = 1usize << k;
            let size = egui::vec2(width, width * 0.75);
            ui.vertical(|ui| {
                ui.label(format!("level {} ({} patches)", k + 1, n * n));
                let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                let painter = ui.painter_at(rect);
                let (pw, ph) = (size.x / n as f32, size.y / n as f32);
                for (p, scores) in level.iter().enumerate() {
                    let (row, col) = (p / n, p % n);
                    let v = scores.get(channel).copied().unwrap_or(f32::NAN);
                    let [r, g, b] = scale_color(scale, v);
                    let cell = egui::Rect::from_min_size(
                        rect.min + egui::vec2(col as f32 * pw, row as f32 * ph),
                        egui::vec2(pw, ph),
                    );
                    painter.rect_filled(cell.shrink(0.5), 0.0, Color32::from_rgb(r, g, b));
                    let text = if scale.position(v) > 0.5 {
                        Color32::BLACK
                    } else {
                        Color32::WHITE
                    };
                    painter.text(
                        cell.center(),
                        egui::Align2::CENTER_CENTER,
                        format!("{v:.2}"),
                        egui::FontId::proportional(if n > 4 { 9.0 } else { 12.0 }),
                        text,
                    );
                }
            });
        }
    });
}

fn labelled_text(ui: &mut egui::Ui, name: &str, text: &mut String) {
    ui.horizontal_wrapped(|ui| {
        let label = ui.label(name);
        ui.add(egui::TextEdit::singleline(text).desired_width(220.0))
            .labelled_by(label.id);
    });
}

/// What the window does by itself once open (`gamap ui --run`, `--screenshot`).
#[derive(Clone, Debug, Default)]
pub struct WindowScript {
    /// Run the selected episode as soon as the window opens.
    pub run_on_start: bool,
    /// Once no run is going (after the first, with `run_on_start`), save a PNG of the window
    /// here and close it.
    pub screenshot: Option<PathBuf>,
    /// After the runs: preview this step of the first run.
    pub preview_step: Option<usize>,
    /// With it: show this storey's GA map (the storey selector; `None`: the agent's storey).
    pub preview_storey: Option<usize>,
    /// After that: pin the preview ("Compare") and make this edit, e.g. `geometric 2=screen`.
    pub edit: Option<String>,
    /// The window's inner size in points (default 1280×900, or 1400×1000 for a screenshot).
    pub window_size: Option<[f32; 2]>,
}

/// Applies `"affordance N=TEXT"` or `"geometric N=TEXT"` to the shown target's set.
fn scripted_edit(state: &mut PanelState, edit: &str) -> Result<(), String> {
    let bad = || {
        format!(
            "--edit '{edit}' is not LIST N=TEXT, e.g. 'geometric 2=screen' (LIST: affordance or geometric, N from 1)"
        )
    };
    let (label, text) = edit.split_once('=').ok_or_else(bad)?;
    let (list, n) = label.trim().split_once(' ').ok_or_else(bad)?;
    let kind = match list {
        "affordance" => Kind::Affordance,
        "geometric" => Kind::Geometric,
        _ => return Err(bad()),
    };
    let i = n
        .trim()
        .parse::<usize>()
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(bad)?
        - 1;
    let len = state.attributes.current_set().map_or(0, |s| match kind {
        Kind::Affordance => s.affordances.len(),
        Kind::Geometric => s.geometric.len(),
    });
    if i >= len {
        return Err(format!(
            "--edit '{edit}': the {list} list has {len} entries"
        ));
    }
    state.edit_set(|s| apply_row_edit(s, RowEdit::Text(kind, i, text.to_string())));
    Ok(())
}

/// The eframe window around a [`PanelState`].
pub struct PanelApp {
    state: PanelState,
    script: WindowScript,
    started: bool,
    /// Scripted preview steps done: 1 = the step shown, 2 = the edit made.
    previewed: u8,
    idle_frames: usize,
    shot_requested: bool,
}

impl PanelApp {
    fn drive_script(&mut self, ui: &mut egui::Ui) {
        if self.script.run_on_start && !self.started {
            self.started = true;
            if let Err(e) = self.state.run_selected() {
                self.state.message = e.to_string();
            }
        }
        let Some(path) = self.script.screenshot.clone() else {
            return;
        };
        let ctx = ui.ctx().clone();
        let shot = ctx.input(|i| {
            i.raw.events.iter().find_map(|e| match e {
                egui::Event::Screenshot { image, .. } => Some(Arc::clone(image)),
                _ => None,
            })
        });
        if let Some(image) = shot {
            let [w, h] = image.size;
            let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
            let saved = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
                .ok_or_else(|| "the screenshot has the wrong size".to_string())
                .and_then(|img| img.save(&path).map_err(|e| e.to_string()));
            for row in &self.state.runs.rows {
                println!("run {}: {}", row.id, row.outcome_text());
            }
            match saved {
                Ok(()) => eprintln!("saved the panel's picture to {}", path.display()),
                Err(e) => eprintln!("could not save {}: {e}", path.display()),
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        // A few quiet frames after the runs end, so the picture shows their final state.
        let running = self.state.runs.busy() || self.state.runs.rows.iter().any(|r| !r.finished());
        if running || self.state.preview.pending() {
            self.idle_frames = 0;
        } else {
            self.idle_frames += 1;
        }
        if !running && self.idle_frames > 2 {
            if self.previewed == 0 {
                self.previewed = 1;
                if let (Some(step), Some(run)) =
                    (self.script.preview_step, self.state.runs.rows.first())
                {
                    let id = run.id;
                    self.state.preview_step(id, step);
                    self.state.preview.storey_shown = self.script.preview_storey;
                    self.idle_frames = 0;
                }
            } else if self.previewed == 1 {
                self.previewed = 2;
                if let Some(edit) = self.script.edit.clone() {
                    self.state.preview.pin();
                    if let Err(e) = scripted_edit(&mut self.state, &edit) {
                        eprintln!("{e}");
                        self.state.message = e;
                    }
                    self.idle_frames = 0;
                }
            }
        }
        if self.idle_frames > 5 && self.previewed == 2 && !self.shot_requested {
            self.shot_requested = true;
            ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(egui::UserData::default()));
        }
        ctx.request_repaint_after(std::time::Duration::from_millis(50));
    }
}

impl eframe::App for PanelApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.drive_script(ui);
        self.state.ui(ui);
    }
}

/// Opens the `gamap ui` window (blocks until it is closed).
pub fn run_window(options: PanelOptions, script: WindowScript) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("gamap panel")
            // Scripted screenshots fill the 1400×1000 Xvfb screen of scripts/screenshot_ui.sh
            // unless it asks for another size.
            .with_inner_size(
                script
                    .window_size
                    .unwrap_or(if script.screenshot.is_some() {
                        [1400.0, 1000.0]
                    } else {
                        [1280.0, 900.0]
                    }),
            ),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    eframe::run_native(
        "gamap panel",
        native,
        Box::new(move |cc| {
            let ctx = cc.egui_ctx.clone();
            let waker = Arc::new(move || ctx.request_repaint());
            let state = PanelState::new(options, waker)?;
            Ok(Box::new(PanelApp {
                state,
                script,
                started: false,
                previewed: 0,
                idle_frames: 0,
                shot_requested: false,
            }) as Box<dyn eframe::App>)
        }),
    )
    .map_err(|e| {
        format!("cannot open the panel window ({e}); is DISPLAY set (an X server, or Xvfb)?")
    })
}

/// A control's range: the config's own ([`gamap_agent::config::ranges`]), so the panel offers
/// exactly the values a config file may hold.
fn knob_range(key: &str) -> std::ops::RangeInclusive<f64> {
    let (lo, hi) = gamap_agent::config::ranges::bound(key)
        .map_or((0.0, f64::MAX), gamap_agent::config::ranges::Bound::limits);
    lo..=hi
}
