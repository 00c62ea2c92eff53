//! Commands, keyboard shortcuts, dropped files and the file dialogs.

#[allow(clippy::wildcard_imports)]
use super::*;

impl EditorApp {
    /// Runs a registry command (from its shortcut or its menu entry).
    pub(super) fn run_command(&mut self, ctx: &egui::Context, c: Command) {
        match c {
            Command::Redo => self.redo(),
            Command::Undo => self.undo(),
            Command::OpenObject => self.dialog_open_object(),
            Command::OpenBackground => self.dialog_open_background(),
            Command::SaveProject => self.dialog_save_project(),
            Command::Export => self.export_ui.open = true,
            Command::ResetLight => self.reset_light(),
            Command::SwitchLightSide => self.edit.light = self.edit.light.switched_side(),
            Command::Fit => self.view = View::default(),
            Command::OneToOne => {
                if let Some(at) = self.composite_at {
                    self.view.zoom = self.view.one_to_one(&at, ctx.pixels_per_point());
                }
            }
            Command::ZoomIn => {
                self.view.zoom = (self.view.zoom * 1.25).min(crate::gui::panes::ZOOM_RANGE.1);
            }
            Command::ZoomOut => {
                self.view.zoom = (self.view.zoom / 1.25).max(crate::gui::panes::ZOOM_RANGE.0);
            }
        }
    }

    pub(super) fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        for info in commands::COMMANDS {
            if info
                .shortcuts
                .iter()
                .any(|s| ctx.input_mut(|i| i.consume_shortcut(s)))
            {
                self.run_command(ctx, info.command);
            }
        }
        let (pressed, shift, no_mods) = ctx.input(|i| {
            let p: Vec<Key> = Layer::ALL
                .iter()
                .map(|l| l.key())
                .chain([
                    commands::GRID,
                    Key::ArrowLeft,
                    Key::ArrowRight,
                    Key::ArrowUp,
                    Key::ArrowDown,
                ])
                .filter(|k| i.key_pressed(*k))
                .collect();
            (
                p,
                i.modifiers.shift,
                !i.modifiers.command && !i.modifiers.alt,
            )
        });
        if !no_mods {
            return;
        }
        for k in pressed {
            if let Some(l) = Layer::ALL.iter().find(|l| l.key() == k) {
                self.maximised = if self.maximised == Some(*l) {
                    None
                } else {
                    Some(*l)
                };
            } else if k == commands::GRID {
                self.maximised = None;
            } else if self.object.is_some() {
                let step =
                    if shift { 10.0 } else { 1.0 } / self.scene.as_ref().map_or(1.0, |s| s.scale);
                let c = &mut self.edit.placement.center;
                match k {
                    Key::ArrowLeft => c[0] -= step,
                    Key::ArrowRight => c[0] += step,
                    Key::ArrowUp => c[1] -= step,
                    Key::ArrowDown => c[1] += step,
                    _ => {}
                }
                self.last_placement_input = Some(Instant::now());
            }
        }
    }

    pub(super) fn handle_dropped_files(&mut self, ctx: &egui::Context, central: ERect) {
        let (dropped, pos) = ctx.input(|i| {
            (
                i.raw
                    .dropped_files
                    .iter()
                    .map(|f| f.path().to_owned())
                    .collect::<Vec<_>>(),
                i.pointer.latest_pos(),
            )
        });
        if dropped.is_empty() {
            return;
        }
        let as_object = pos.is_some_and(|p| p.x > central.center().x);
        for path in dropped {
            if is_project_file(&path) {
                self.open_project(&path);
            } else if !is_image_file(&path) {
                self.errors.push(format!(
                    "not an image or project file (png, jpg, tif, webp, exr, .relight.json): {}",
                    path.display()
                ));
            } else if as_object {
                self.open_object(Source::File { path, mask: None });
            } else {
                self.open_background(Source::File { path, mask: None });
            }
        }
    }

    pub(super) fn drop_overlay(&self, ui: &egui::Ui, central: ERect) {
        let hovering = ui.input(|i| !i.raw.hovered_files.is_empty());
        if !hovering {
            return;
        }
        let painter = ui.ctx().layer_painter(egui::LayerId::new(
            egui::Order::Foreground,
            egui::Id::unique("relight-drop"),
        ));
        let pos = ui.input(|i| i.pointer.latest_pos());
        let (left, right) = central.split_left_right_at_x(central.center().x);
        for (r, text, active) in [
            (
                left,
                "Drop: background",
                pos.is_some_and(|p| p.x <= central.center().x),
            ),
            (
                right,
                "Drop: object",
                pos.is_some_and(|p| p.x > central.center().x),
            ),
        ] {
            let fill = if active {
                Color32::from_rgba_unmultiplied(40, 120, 255, 110)
            } else {
                Color32::from_rgba_unmultiplied(0, 0, 0, 150)
            };
            painter.rect_filled(r.shrink(6.0), 8.0, fill);
            painter.text(
                r.center(),
                egui::Align2::CENTER_CENTER,
                text,
                egui::FontId::proportional(28.0),
                Color32::WHITE,
            );
        }
        painter.text(
            central.center_bottom() - Vec2::new(0.0, 24.0),
            egui::Align2::CENTER_CENTER,
            "project files (.relight.json) open the project",
            egui::FontId::proportional(16.0),
            Color32::WHITE,
        );
    }

    pub(super) fn dialog_open_background(&mut self) {
        if let Some(path) = image_dialog().set_title("Open background").pick_file() {
            self.open_background(Source::File { path, mask: None });
        }
    }

    pub(super) fn dialog_open_object(&mut self) {
        if let Some(path) = image_dialog().set_title("Open object").pick_file() {
            self.open_object(Source::File { path, mask: None });
        }
    }

    pub(super) fn dialog_open_mask(&mut self) {
        if let Some(path) = image_dialog().set_title("Open mask").pick_file() {
            self.open_mask(path);
        }
    }

    pub(super) fn dialog_open_project(&mut self) {
        if let Some(path) = rfd::FileDialog::new()
            .set_title("Open project")
            .add_filter("relight project", &["json"])
            .pick_file()
        {
            self.open_project(&path);
        }
    }

    pub(super) fn dialog_save_project(&mut self) {
        if let Some(path) = rfd::FileDialog::new()
            .set_title("Save project")
            .set_file_name("project.relight.json")
            .add_filter("relight project", &["json"])
            .save_file()
        {
            self.save_project(&path);
        }
    }
}
