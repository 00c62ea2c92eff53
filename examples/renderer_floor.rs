//! The frame interval of a bare eframe window, the floor under the editor's
//! `--bench-drag` frame interval on a renderer (README "Renderer").
//!
//! ```sh
//! cargo build --release --example renderer_floor
//! xvfb-run -a -s "-screen 0 1600x1000x24" target/release/examples/renderer_floor wgpu images
//! ```
//!
//! Arguments: `wgpu` or `glow` (default wgpu); `images` draws four
//! 1600x1066 textures scaled into a 2x2 grid as the editor's panes are
//! (`half`: 800x533 ones). A 1440x900 window redraws continuously; after
//! 10 warm-up frames it prints the mean and p95 interval of the next 120.

#![allow(clippy::print_stdout)] // its one result line is the output

use std::time::Instant;

use eframe::egui;

const FRAMES: usize = 120;

struct Probe {
    last: Option<Instant>,
    frames: usize,
    gaps: Vec<f64>,
    texture_size: Option<[usize; 2]>,
    textures: Vec<egui::TextureHandle>,
}

impl eframe::App for Probe {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        if let (Some(last), true) = (self.last, self.frames > 10) {
            self.gaps.push((now - last).as_secs_f64() * 1e3);
        }
        self.last = Some(now);
        self.frames += 1;
        if let (Some([w, h]), true) = (self.texture_size, self.textures.is_empty()) {
            for i in 0..4u8 {
                let img = egui::ColorImage::new(
                    [w, h],
                    vec![egui::Color32::from_gray(60 + i * 30); w * h],
                );
                let name = format!("probe-{i}");
                self.textures.push(
                    ui.ctx()
                        .load_texture(name, img, egui::TextureOptions::LINEAR),
                );
            }
        }
        let ids: Vec<egui::TextureId> = self.textures.iter().map(egui::TextureHandle::id).collect();
        egui::CentralPanel::default().show(ui, |ui| {
            ui.label(format!("frame {}", self.frames));
            let r = ui.max_rect();
            let cell = egui::vec2(r.width() / 2.0, r.height() / 2.0);
            let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            for (i, id) in ids.iter().enumerate() {
                let min = r.min + egui::vec2((i % 2) as f32 * cell.x, (i / 2) as f32 * cell.y);
                let rect = egui::Rect::from_min_size(min, cell - egui::vec2(2.0, 2.0));
                ui.painter().image(*id, rect, uv, egui::Color32::WHITE);
            }
        });
        if self.gaps.len() >= FRAMES {
            let mut g = self.gaps.clone();
            g.sort_by(f64::total_cmp);
            let mean = g.iter().sum::<f64>() / g.len() as f64;
            println!("mean {mean:.1} ms, p95 {:.1} ms", g[g.len() * 95 / 100]);
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}

fn main() -> eframe::Result {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let has = |a: &str| args.iter().any(|x| x == a);
    let renderer = if has("glow") {
        eframe::Renderer::Glow
    } else {
        eframe::Renderer::Wgpu
    };
    let texture_size = match (has("images"), has("half")) {
        (false, _) => None,
        (true, false) => Some([1600, 1066]),
        (true, true) => Some([800, 533]),
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1440.0, 900.0]),
        renderer,
        ..Default::default()
    };
    eframe::run_native(
        "renderer floor",
        options,
        Box::new(move |_| {
            Ok(Box::new(Probe {
                last: None,
                frames: 0,
                gaps: Vec::new(),
                texture_size,
                textures: Vec::new(),
            }))
        }),
    )
}
