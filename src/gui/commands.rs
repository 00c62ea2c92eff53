//! The editor's commands in one registry: label, help line and shortcuts.
//! The key handler, the menus and the shortcuts window all read it, so a
//! shortcut is written once (`EditorApp::run_command` says what each does).

use eframe::egui::{self, Key, KeyboardShortcut, Modifiers};

/// A command with a shortcut. The order is the key handler's: a shortcut
/// that extends another with Shift comes first (egui matches `Ctrl+Z` on
/// `Ctrl+Shift+Z` too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    Redo,
    Undo,
    OpenObject,
    OpenBackground,
    SaveProject,
    Export,
    ResetLight,
    SwitchLightSide,
    Fit,
    OneToOne,
    ZoomIn,
    ZoomOut,
}

/// What the registry knows of a command.
#[derive(Debug)]
pub struct CommandInfo {
    pub command: Command,
    /// The menu label.
    pub label: &'static str,
    /// The shortcuts window's line.
    pub help: &'static str,
    /// Every shortcut that runs it (the first is the main one).
    pub shortcuts: &'static [KeyboardShortcut],
}

const CMD: Modifiers = Modifiers::COMMAND;
const CMD_SHIFT: Modifiers = Modifiers::COMMAND.plus(Modifiers::SHIFT);

/// Every command, in [`Command`] order.
pub const COMMANDS: &[CommandInfo] = &[
    CommandInfo {
        command: Command::Redo,
        label: "Redo",
        help: "redo",
        shortcuts: &[
            KeyboardShortcut::new(CMD_SHIFT, Key::Z),
            KeyboardShortcut::new(CMD, Key::Y),
        ],
    },
    CommandInfo {
        command: Command::Undo,
        label: "Undo",
        help: "undo",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::Z)],
    },
    CommandInfo {
        command: Command::OpenObject,
        label: "Open object…",
        help: "open an object photo",
        shortcuts: &[KeyboardShortcut::new(CMD_SHIFT, Key::O)],
    },
    CommandInfo {
        command: Command::OpenBackground,
        label: "Open background…",
        help: "open a background photo",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::O)],
    },
    CommandInfo {
        command: Command::SaveProject,
        label: "Save project…",
        help: "save the project",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::S)],
    },
    CommandInfo {
        command: Command::Export,
        label: "Export…",
        help: "export the composite or the layers",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::E)],
    },
    CommandInfo {
        command: Command::ResetLight,
        label: "Reset light to estimate",
        help: "reset the light to the estimate",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::R)],
    },
    CommandInfo {
        command: Command::SwitchLightSide,
        label: "Light behind / in front of the object",
        help: "move the light behind the object, or back in front",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::L)],
    },
    CommandInfo {
        command: Command::Fit,
        label: "Fit",
        help: "fit the view",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::Num0)],
    },
    CommandInfo {
        command: Command::OneToOne,
        label: "1:1 pixels",
        help: "one image pixel per screen pixel",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::Num1)],
    },
    CommandInfo {
        command: Command::ZoomIn,
        label: "Zoom in",
        help: "zoom in",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::Plus)],
    },
    CommandInfo {
        command: Command::ZoomOut,
        label: "Zoom out",
        help: "zoom out",
        shortcuts: &[KeyboardShortcut::new(CMD, Key::Minus)],
    },
];

impl Command {
    /// Its registry entry.
    #[must_use]
    pub fn info(self) -> &'static CommandInfo {
        &COMMANDS[self as usize]
    }

    /// Its shortcuts as the platform writes them ("Ctrl+Z / Ctrl+Y").
    #[must_use]
    pub fn shortcut_text(self, ctx: &egui::Context) -> String {
        self.info()
            .shortcuts
            .iter()
            .map(|s| ctx.format_shortcut(s))
            .collect::<Vec<_>>()
            .join(" / ")
    }

    /// A menu button for it (label and shortcut text); whether it was clicked.
    pub fn button(self, ui: &mut egui::Ui, enabled: bool) -> bool {
        let text = self.shortcut_text(ui.ctx());
        ui.add_enabled(
            enabled,
            egui::Button::new(self.info().label).shortcut_text(text),
        )
        .clicked()
    }
}

/// Held: show the original (before) in the composite pane.
pub const COMPARE: Key = Key::B;
/// Back to the 2x2 grid.
pub const GRID: Key = Key::Escape;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_registry_is_in_command_order_and_no_shortcut_is_taken_twice() {
        for (i, c) in COMMANDS.iter().enumerate() {
            assert_eq!(c.command as usize, i, "{:?}", c.command);
        }
        let all: Vec<_> = COMMANDS.iter().flat_map(|c| c.shortcuts.iter()).collect();
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert!(a != b, "{a:?} twice");
            }
        }
    }
}
