//! The scene's layer textures, made when a pane first draws them or one a frame.
//!
//! A new background brings eleven display-size layers and the clean
//! background the object is dragged over (1600x1066 RGBA each at the demo's
//! size). Uploading all twelve in the frame the scene landed cost that frame
//! 80-157 ms of CPU under a software rasteriser (`--bench-open`'s longest frame
//! CPU; 35 ms since). Now a texture is made when a pane first draws it, and at most one
//! more a frame ([`LayerTextures::upload_next`]); a write into a layer not
//! made yet waits, in order, and is applied when it is.

use std::collections::HashMap;
use std::sync::Arc;

use eframe::egui::{self, ColorImage, TextureHandle, TextureOptions};

use crate::gui::panes::Layer;

/// What a texture shows: a layer, or the clean background under a dragged object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TextureKey {
    Layer(Layer),
    Background,
}

impl TextureKey {
    fn name(self) -> String {
        match self {
            Self::Layer(l) => l.texture_name(),
            Self::Background => "relight-background".to_owned(),
        }
    }
}

/// A texture not made yet: the image it starts from and the writes since.
struct Waiting {
    base: Arc<ColorImage>,
    writes: Vec<([usize; 2], ColorImage)>,
}

/// The scene's textures, made lazily (see the module docs).
#[derive(Default)]
pub struct LayerTextures {
    made: HashMap<TextureKey, TextureHandle>,
    waiting: HashMap<TextureKey, Waiting>,
    options: TextureOptions,
    /// Whether this frame made a texture (see [`Self::begin_frame`]).
    made_in_frame: bool,
}

impl LayerTextures {
    /// Forgets every texture; `images` become the textures to make, and the
    /// naive paste's ([`Layer::Original`]) also the clean background's (a
    /// texture of its own: the layer's gets the object written into it).
    pub fn reset(&mut self, images: &HashMap<Layer, Arc<ColorImage>>, options: TextureOptions) {
        self.made.clear();
        self.waiting.clear();
        self.options = options;
        let layers = images.iter().map(|(l, img)| (TextureKey::Layer(*l), img));
        let background = images
            .get(&Layer::Original)
            .map(|b| (TextureKey::Background, b));
        for (key, img) in layers.chain(background) {
            self.waiting.insert(
                key,
                Waiting {
                    base: img.clone(),
                    writes: Vec::new(),
                },
            );
        }
    }

    /// Called once at the start of each frame.
    pub fn begin_frame(&mut self) {
        self.made_in_frame = false;
    }

    /// The texture of `key`, made now if it was waiting; `None` if the scene has no such image.
    pub fn get(&mut self, ctx: &egui::Context, key: TextureKey) -> Option<&TextureHandle> {
        self.make(ctx, key);
        self.made.get(&key)
    }

    /// Writes `img` at `at` into `key`'s texture (or queues it until the texture is made).
    pub fn write(&mut self, key: TextureKey, at: [usize; 2], img: ColorImage) {
        if let Some(t) = self.made.get_mut(&key) {
            t.set_partial(at, img, self.options);
        } else if let Some(w) = self.waiting.get_mut(&key) {
            w.writes.push((at, img));
        }
    }

    /// Makes one waiting texture (in [`Layer::ALL`]'s order, the background
    /// last) unless this frame already made one. Returns whether any still wait.
    pub fn upload_next(&mut self, ctx: &egui::Context) -> bool {
        if !self.made_in_frame {
            let next = Layer::ALL
                .into_iter()
                .map(TextureKey::Layer)
                .chain([TextureKey::Background])
                .find(|k| self.waiting.contains_key(k));
            if let Some(k) = next {
                self.make(ctx, k);
            }
        }
        !self.waiting.is_empty()
    }

    /// Whether `key`'s texture exists or waits to be made.
    #[cfg(test)]
    fn has(&self, key: TextureKey) -> bool {
        self.made.contains_key(&key) || self.waiting.contains_key(&key)
    }

    /// How many textures wait to be made.
    #[cfg(test)]
    fn waiting(&self) -> usize {
        self.waiting.len()
    }

    fn make(&mut self, ctx: &egui::Context, key: TextureKey) {
        let Some(w) = self.waiting.remove(&key) else {
            return;
        };
        let mut t = ctx.load_texture(key.name(), w.base, self.options);
        for (at, img) in w.writes {
            t.set_partial(at, img, self.options);
        }
        self.made.insert(key, t);
        self.made_in_frame = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: usize, h: usize, v: u8) -> ColorImage {
        ColorImage::new([w, h], vec![egui::Color32::from_gray(v); w * h])
    }

    fn scene(layers: [Layer; 3]) -> HashMap<Layer, Arc<ColorImage>> {
        layers
            .into_iter()
            .map(|l| (l, Arc::new(image(8, 6, 10))))
            .collect()
    }

    #[test]
    fn nothing_is_uploaded_until_drawn_or_one_a_frame() {
        let ctx = egui::Context::default();
        let mut t = LayerTextures::default();
        // The naive paste's image is the clean background's too.
        let layers = [Layer::Composite, Layer::Albedo, Layer::Original];
        t.reset(&scene(layers), TextureOptions::LINEAR);
        assert_eq!(t.waiting(), 4);
        // A pane draws the albedo: made now; that frame makes no other.
        t.begin_frame();
        assert!(t.get(&ctx, TextureKey::Layer(Layer::Albedo)).is_some());
        assert!(t.upload_next(&ctx));
        assert_eq!(t.waiting(), 3);
        // Later frames make one each, the background last.
        for left in [2, 1, 0] {
            t.begin_frame();
            assert_eq!(t.upload_next(&ctx), left > 0);
            assert_eq!(t.waiting(), left);
        }
        assert!(t.has(TextureKey::Background));
        assert!(t.get(&ctx, TextureKey::Layer(Layer::Shading)).is_none());
        assert!(!t.has(TextureKey::Layer(Layer::Shading)));
    }

    #[test]
    fn writes_wait_for_their_texture_and_apply_in_order() {
        let ctx = egui::Context::default();
        let mut t = LayerTextures::default();
        // No naive paste: no background either.
        let layers = [Layer::Composite, Layer::Albedo, Layer::Depth];
        t.reset(&scene(layers), TextureOptions::LINEAR);
        let key = TextureKey::Layer(Layer::Depth);
        t.write(key, [1, 1], image(2, 2, 200));
        t.write(key, [2, 2], image(2, 2, 100));
        // A write into a layer the scene lacks is dropped, not kept.
        t.write(TextureKey::Layer(Layer::Shadow), [0, 0], image(1, 1, 0));
        assert_eq!(t.waiting.get(&key).map(|w| w.writes.len()), Some(2));
        t.begin_frame();
        let made = t.get(&ctx, key).map(|h| (h.id(), h.size()));
        let Some((id, size)) = made else {
            panic!("the depth texture was not made");
        };
        assert_eq!(size, [8, 6]);
        assert!(!t.has(TextureKey::Layer(Layer::Shadow)));
        // Both writes reached egui's texture manager as partial updates after the whole image.
        let updates = |ctx: &egui::Context| -> Vec<Option<[usize; 2]>> {
            let mut delta = ctx.tex_manager().write().take_delta();
            let pos = delta
                .set
                .get(&id)
                .map(|ds| ds.iter().map(|d| d.pos).collect())
                .unwrap_or_default();
            delta.clear();
            pos
        };
        assert_eq!(updates(&ctx), vec![None, Some([1, 1]), Some([2, 2])]);
        // Once made, writes go straight to the texture.
        t.write(key, [0, 0], image(1, 1, 0));
        assert_eq!(updates(&ctx), vec![Some([0, 0])]);
    }
}
