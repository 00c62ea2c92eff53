//! The menu bar, the status bar and the windows (problems, export, shortcuts).

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::infer::builtin;

impl EditorApp {
    pub(super) fn menu_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New (demo scene)").clicked() {
                    self.light_from_estimate = true;
                    self.open_background(Source::Demo);
                    self.open_object(Source::Demo);
                    ui.close();
                }
                for c in [Command::OpenBackground, Command::OpenObject] {
                    if c.button(ui, true) {
                        ui.close();
                        self.run_command(ui.ctx(), c);
                    }
                }
                if ui.button("Open mask…").clicked() {
                    ui.close();
                    self.dialog_open_mask();
                }
                if ui.button("Open project…").clicked() {
                    ui.close();
                    self.dialog_open_project();
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.entries.is_empty() {
                        ui.label("(none)");
                    }
                    for e in self.recent.entries.clone() {
                        let kind = match e.kind {
                            RecentKind::Background => "background",
                            RecentKind::Object => "object",
                            RecentKind::Project => "project",
                        };
                        if ui.button(format!("{kind}: {}", e.path.display())).clicked() {
                            ui.close();
                            match e.kind {
                                RecentKind::Background => self.open_background(Source::File {
                                    path: e.path,
                                    mask: None,
                                }),
                                RecentKind::Object => self.open_object(Source::File {
                                    path: e.path,
                                    mask: e.mask,
                                }),
                                RecentKind::Project => self.open_project(&e.path),
                            }
                        }
                    }
                });
                ui.separator();
                for c in [Command::SaveProject, Command::Export] {
                    if c.button(ui, true) {
                        ui.close();
                        self.run_command(ui.ctx(), c);
                    }
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Edit", |ui| {
                let can = [
                    (Command::Undo, self.history.can_undo(&self.edit)),
                    (Command::Redo, self.history.can_redo()),
                ];
                for (c, enabled) in can {
                    if c.button(ui, enabled) {
                        self.run_command(ui.ctx(), c);
                        ui.close();
                    }
                }
                ui.separator();
                for c in [Command::ResetLight, Command::SwitchLightSide] {
                    if c.button(ui, true) {
                        self.run_command(ui.ctx(), c);
                        ui.close();
                    }
                }
                if ui
                    .add(egui::Button::new("Nudge object").shortcut_text("Arrows (Shift: 10 px)"))
                    .clicked()
                {
                    ui.close();
                }
            });
            ui.menu_button("View", |ui| {
                for l in Layer::ALL {
                    let key = format!("{:?}", l.key()).replace("Num", "");
                    if ui
                        .add(
                            egui::Button::selectable(self.maximised == Some(l), l.name())
                                .shortcut_text(key),
                        )
                        .clicked()
                    {
                        self.maximised = Some(l);
                        ui.close();
                    }
                }
                if ui
                    .add(
                        egui::Button::selectable(self.maximised.is_none(), "2x2 grid")
                            .shortcut_text("Esc"),
                    )
                    .clicked()
                {
                    self.maximised = None;
                    ui.close();
                }
                ui.separator();
                for c in [Command::Fit, Command::OneToOne] {
                    if c.button(ui, true) {
                        self.run_command(ui.ctx(), c);
                        ui.close();
                    }
                }
                ui.add(egui::Button::new("Zoom").shortcut_text("Wheel / pinch, Ctrl+= Ctrl+-"));
                ui.add(egui::Button::new("Pan").shortcut_text("Space-drag / middle-drag"));
                ui.add(egui::Button::new("Compare with original").shortcut_text("hold B"));
                ui.add(egui::Button::new("Maximise pane").shortcut_text("double-click"));
            });
            ui.menu_button("Help", |ui| {
                if ui.button("Shortcuts").clicked() {
                    self.shortcuts_open = true;
                    ui.close();
                }
            });
        });
    }

    pub(super) fn status_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            // The library's path makes the label longer than the bar: it goes to the hover text.
            let label = &self.config.backend_label;
            let short = label.split(" from ").next().unwrap_or(label);
            ui.label(format!("backend: {short}"))
                .on_hover_text(label.as_str());
            ui.separator();
            // Each stage: "learned …" when it runs the shipped network, else its own name.
            let stages = &self.config.stages;
            let shipped = [
                (
                    "layers",
                    stages.intrinsic.name(),
                    builtin::INTRINSIC_NAME,
                    "learned (RGB shading)",
                ),
                (
                    "normals",
                    stages.normals.name(),
                    builtin::NORMALS_NAME,
                    "learned (object), layout prior (scene)",
                ),
                ("depth", stages.depth.name(), builtin::DEPTH_NAME, "learned"),
                (
                    "light",
                    stages.light.name(),
                    builtin::LIGHT_NAME,
                    "learned direction",
                ),
            ];
            for (what, stage, name, learned) in shipped {
                ui.label(stage_label(what, stage, name, learned));
                ui.separator();
            }
            // The shipped network's name is long: the bar says "learned"
            // (as for the other stages) and the hover text names it.
            let resh = self.config.stages.reshader.name().to_owned();
            let short = stage_label("re-shader", &resh, builtin::RESHADE_NAME, "learned");
            let t = match (self.edit.reshading, self.stats.last_reshade) {
                (false, _) => "re-shading off".to_owned(),
                (true, Some(d)) => format!("{short} · last {:.1} ms", d.as_secs_f64() * 1e3),
                (true, None) => short,
            };
            ui.label(t).on_hover_text(format!("re-shader: {resh}"));
            ui.separator();
            let mut cancel = false;
            let jobs: Vec<(String, f32, String)> = self
                .jobs
                .running()
                .map(|j| {
                    let (i, stage) = j.progress();
                    let n = j.stages.len();
                    (
                        j.name.clone(),
                        j.fraction(),
                        format!("{stage} ({}/{n})", i + 1),
                    )
                })
                .collect();
            for (name, f, stage) in &jobs {
                ui.label(name);
                ui.add(
                    egui::ProgressBar::new(*f)
                        .desired_width(120.0)
                        .text(stage.as_str()),
                );
            }
            if !jobs.is_empty() && ui.button("Cancel").clicked() {
                cancel = true;
            }
            if cancel {
                self.cancel_jobs();
            }
            if jobs.is_empty() {
                if self.placement_pending() {
                    ui.label("placing…");
                } else if let Some(n) = self.notes.last() {
                    ui.label(n);
                }
            }
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
                if let Some(s) = &self.scene {
                    ui.label(format!("{}x{}", s.full.width(), s.full.height()));
                }
            });
        });
    }

    pub(super) fn errors_ui(&mut self, ctx: &egui::Context) {
        if self.errors.is_empty() {
            return;
        }
        let mut dismiss = false;
        egui::Window::new("Problem")
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_TOP, Vec2::new(0.0, 60.0))
            .show(ctx, |ui| {
                for e in self.errors.iter().rev().take(5) {
                    ui.colored_label(Color32::from_rgb(255, 120, 100), e);
                }
                ui.label("The session is unchanged.");
                if ui.button("Dismiss").clicked() {
                    dismiss = true;
                }
            });
        if dismiss {
            self.errors.clear();
        }
    }

    pub(super) fn export_window(&mut self, ctx: &egui::Context) {
        if !self.export_ui.open {
            return;
        }
        let mut open = true;
        let mut action = None;
        egui::Window::new("Export")
            .open(&mut open)
            .collapsible(false)
            .show(ctx, |ui| {
                ui.label("Full resolution; files are written atomically and never over an input.");
                ui.horizontal(|ui| {
                    for f in [ExportFormat::Png8, ExportFormat::Png16, ExportFormat::Exr] {
                        if ui.radio(self.export_ui.format == f, f.label()).clicked() {
                            self.export_ui.format = f;
                            let p =
                                PathBuf::from(&self.export_ui.path).with_extension(f.extension());
                            self.export_ui.path = p.display().to_string();
                        }
                    }
                });
                ui.horizontal(|ui| {
                    let l = ui.label("Composite file");
                    ui.text_edit_singleline(&mut self.export_ui.path)
                        .labelled_by(l.id);
                    if ui.button("Browse…").clicked() {
                        if let Some(p) = rfd::FileDialog::new()
                            .set_file_name(format!(
                                "composite.{}",
                                self.export_ui.format.extension()
                            ))
                            .save_file()
                        {
                            self.export_ui.path = p.display().to_string();
                        }
                    }
                });
                if ui.button("Export composite").clicked() {
                    let mut path = PathBuf::from(self.export_ui.path.trim());
                    if path.extension().and_then(|e| e.to_str())
                        != Some(self.export_ui.format.extension())
                    {
                        path = path.with_extension(self.export_ui.format.extension());
                    }
                    action = Some(ExportTarget::Composite {
                        path,
                        format: self.export_ui.format,
                    });
                }
                ui.separator();
                ui.horizontal(|ui| {
                    let l = ui.label("Layers folder");
                    ui.text_edit_singleline(&mut self.export_ui.layers_dir)
                        .labelled_by(l.id);
                    if ui.button("Choose…").clicked() {
                        if let Some(p) = rfd::FileDialog::new().pick_folder() {
                            self.export_ui.layers_dir = p.display().to_string();
                        }
                    }
                });
                if ui.button("Export all layers").clicked() {
                    action = Some(ExportTarget::Layers {
                        dir: PathBuf::from(self.export_ui.layers_dir.trim()),
                    });
                }
                if let Some(p) = &self.last_exported {
                    ui.small(format!("last: {}", p.display()));
                }
            });
        self.export_ui.open = open;
        if let Some(t) = action {
            self.export(t);
        }
    }

    pub(super) fn shortcuts_window(&mut self, ctx: &egui::Context) {
        let mut open = self.shortcuts_open;
        egui::Window::new("Shortcuts")
            .open(&mut open)
            .show(ctx, |ui| {
                egui::Grid::new("shortcuts").show(ui, |ui| {
                    let rows: &[(&str, &str)] = &[
                        ("1..9, 0", "maximise a layer (again: back to the grid)"),
                        ("Esc", "2x2 grid"),
                        ("double-click a pane", "maximise / restore it"),
                        (
                            "wheel, pinch",
                            "zoom (over the object in the composite: scale it)",
                        ),
                        ("space-drag, middle-drag", "pan"),
                        ("drag in the composite", "move the object"),
                        ("arrows (Shift)", "nudge the object 1 (10) px"),
                        ("drag on the sphere", "light direction"),
                        ("hold B", "compare with the original"),
                    ];
                    for (k, what) in rows {
                        ui.monospace(*k);
                        ui.label(*what);
                        ui.end_row();
                    }
                    for info in commands::COMMANDS {
                        ui.monospace(info.command.shortcut_text(ui.ctx()));
                        ui.label(info.help);
                        ui.end_row();
                    }
                });
            });
        self.shortcuts_open = open;
    }
}

/// `what: learned` when the stage runs the shipped network `builtin`, else
/// `what: <stage name>`.
fn stage_label(what: &str, stage: &str, builtin: &str, learned: &str) -> String {
    if stage.contains(builtin) {
        format!("{what}: {learned}")
    } else {
        format!("{what}: {stage}")
    }
}
