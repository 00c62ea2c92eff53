//! What each subcommand does, over the pipeline library.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::Vec3;
use relight::color::Transfer;
use relight::compose::{paste, Placement};
use relight::decode::{check_mask, find_image, load_mask, load_raster, Limits};
use relight::export::{check_not_input, output_format, save_json, save_raster};
use relight::infer::{build_stages, Config, StageSetup};
use relight::light::LightOverride;
use relight::pipeline::{
    analyse_scene, harmonize, no_progress, scene_image, AlbedoMode, Harmonization, Options, Stages,
};
use relight::raster::Raster;
use relight::shadow::ShadowSettings;
use relight::Error;

use super::args::{
    AlbedoArgs, Cli, ColorArg, Command, CommonArgs, ComposeArgs, EstimateLightArgs, HarmonizeArgs,
    LightArgs, ShadowArgs, ShadowSwitch,
};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let verbose = cli.verbose;
    match &cli.command {
        #[cfg(feature = "gui")]
        None => {
            if super::gui::has_display() {
                let args = super::gui::GuiArgs::default_window();
                let renderer = super::gui::PendingRenderer::start(args.renderer);
                super::gui::run(&args, &stage_setup(&cli)?, verbose, renderer)
            } else {
                usage();
                bail!("the editor needs a display (DISPLAY or WAYLAND_DISPLAY is not set); the commands above run without one")
            }
        }
        #[cfg(not(feature = "gui"))]
        None => {
            usage();
            bail!("this relight was built without the editor (the `gui` feature); the commands above run without it")
        }
        #[cfg(feature = "gui")]
        Some(Command::Gui(a)) => {
            // The renderer's adapter query overlaps the models' loading.
            let renderer = super::gui::PendingRenderer::start(a.renderer);
            super::gui::run(a, &stage_setup(&cli)?, verbose, renderer)
        }
        Some(Command::Harmonize(a)) => harmonize_cmd(a, &stage_setup(&cli)?, verbose),
        Some(Command::Compose(a)) => compose_cmd(a, &stage_setup(&cli)?, verbose),
        Some(Command::EstimateLight(a)) => estimate_light_cmd(a, &stage_setup(&cli)?, verbose),
        Some(Command::Models(a)) => super::models::models_cmd(a, &config(&cli)?, cli.backend),
        Some(Command::InferNpy(a)) => super::models::infer_npy_cmd(a, &config(&cli)?, cli.backend),
    }
}

/// The configuration file (`--config` or the default) with `--model` applied.
pub fn config(cli: &Cli) -> Result<Config> {
    let mut cfg = Config::load_or_default(cli.config.as_deref())?;
    for (slot, path) in &cli.models {
        cfg.set_model(*slot, path.clone());
    }
    let reshade = match &cli.command {
        Some(Command::Harmonize(a)) => a.reshade.reshade.clone(),
        Some(Command::Compose(a)) => a.reshade.reshade.clone(),
        _ => None,
    };
    if let Some(path) = reshade {
        cfg.set_model(relight::infer::slots::Slot::Reshade, path);
    }
    Ok(cfg)
}

/// The stages for this command line; model problems become warnings (stderr).
fn stage_setup(cli: &Cli) -> Result<StageSetup> {
    let setup = build_stages(&config(cli)?, cli.backend);
    print_warnings(&setup);
    if cli.verbose && relight::infer::backend::active().is_some() {
        eprintln!("inference: {}", relight::infer::backend_label());
    }
    Ok(setup)
}

/// Prints (and clears) the model warnings collected so far.
fn print_warnings(setup: &StageSetup) {
    for w in setup.warnings.drain() {
        eprintln!("relight: warning: {}", w.replace('\n', " "));
    }
}

#[allow(clippy::print_stdout)]
fn usage() {
    println!(
        "relight: illumination-aware compositing (intrinsic harmonization)\n\n\
         usage:\n  \
         relight harmonize --bg BG --composite C --mask M --out OUT.png [--light-json L.json] [--layers DIR]\n  \
         relight harmonize --input-dir D --output-dir O\n  \
         relight compose --bg BG --fg FG [--mask M] [--at X,Y] [--scale S] [--light X,Y,Z] [--ambient C] --out OUT.png\n  \
         relight estimate-light --image BG [--normals N.png] [--json]\n  \
         relight gui [--bg F] [--fg F [--mask F]]   (the editor; `relight` alone opens it on a demo scene)\n\n\
         Run `relight --help` or `relight <command> --help` for every flag."
    );
}

fn transfer(gamma: Option<f32>) -> Transfer {
    gamma.map_or(Transfer::Srgb, Transfer::Gamma)
}

fn options(common: &CommonArgs, shadow: &ShadowArgs) -> Options {
    Options {
        max_size: common.max_size as usize,
        transfer: transfer(common.gamma),
        shadow: ShadowSettings {
            enabled: shadow.shadow != ShadowSwitch::Off,
            opacity: shadow.shadow_opacity,
            softness: shadow.shadow_softness,
        },
        shadow_assume_ground: shadow.shadow == ShadowSwitch::On,
        fine_shading: common.fine_shading,
        ..Options::default()
    }
}

fn albedo_mode(a: &AlbedoArgs) -> Result<AlbedoMode> {
    if let Some(p) = &a.albedo_edit {
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("cannot read the albedo edit {}", p.display()))?;
        let e = relight::harmonize::AlbedoEdit::parse(&text)
            .with_context(|| format!("bad albedo edit {}", p.display()))?;
        return Ok(AlbedoMode::Manual(e));
    }
    Ok(if a.no_albedo {
        AlbedoMode::Off
    } else {
        AlbedoMode::Auto {
            strength: a.albedo_strength,
            parts: a.albedo_parts,
        }
    })
}

/// The override from `--light-from` (the whole light), then `--light`,
/// `--strength` (rescales whichever light is used), `--ambient` and the colours.
fn light_override(l: &LightArgs) -> Result<LightOverride> {
    let from = match &l.light_from {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read the light record {}", p.display()))?;
            Some(
                relight::light::LightJson::parse(&text)
                    .with_context(|| format!("bad light record {}", p.display()))?,
            )
        }
        None => None,
    };
    Ok(LightOverride {
        direction: l.light.or(from.map(|f| f.direction)),
        strength: l.strength,
        ambient: l.ambient.or(from.map(|f| f.ambient)),
        color: match l.light_color {
            Some(ColorArg::Rgb(c)) => Some(c),
            Some(ColorArg::White) => Some(relight::light::WHITE),
            None => from.map(|f| f.color),
        },
        ambient_color: match (l.ambient_color, l.light_color) {
            (Some(c), _) => Some(c),
            (None, Some(ColorArg::White)) => Some(relight::light::WHITE),
            (None, _) => from.map(|f| f.ambient_color),
        },
        shadow_tip: l.shadow_tip.map(glam::Vec2::from),
    })
}

/// The record files a run reads (`--light-from`, `--albedo-edit`): inputs
/// no output may replace.
fn records<'a>(light: &'a LightArgs, albedo: &'a AlbedoArgs) -> impl Iterator<Item = &'a Path> {
    light
        .light_from
        .as_deref()
        .into_iter()
        .chain(albedo.albedo_edit.as_deref())
}

/// Checks an image output path before any work: known format, then [`check_destination`].
fn check_output(out: &Path, inputs: &[&Path]) -> Result<()> {
    output_format(out)?;
    check_destination(out, inputs)
}

/// Checks an output path before any work: its folder exists and it is not an input.
fn check_destination(out: &Path, inputs: &[&Path]) -> Result<()> {
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(Error::Write {
            path: out.to_owned(),
            reason: "folder does not exist".into(),
        }
        .into());
    }
    check_not_input(out, inputs)?;
    Ok(())
}

/// Refuses a `--layers` folder where a layer file would replace an input or
/// one of the other outputs (DESIGN §7).
fn check_layers(dir: &Path, inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
    for name in relight::pipeline::layer_names() {
        let layer = dir.join(name);
        check_not_input(&layer, inputs)?;
        if outputs.iter().any(|o| same_destination(o, &layer)) {
            bail!(
                "--layers would overwrite this output with its {name} layer: {}",
                layer.display()
            );
        }
    }
    Ok(())
}

/// Whether two paths, existing or not, name the same file (folders resolved, names compared).
fn same_destination(a: &Path, b: &Path) -> bool {
    let resolve = |p: &Path| {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::canonicalize(dir)
            .ok()
            .zip(p.file_name().map(|n| n.to_owned()))
    };
    match (resolve(a), resolve(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

struct Job<'a> {
    bg: &'a Path,
    composite: &'a Path,
    mask: &'a Path,
    out: &'a Path,
    light_json: Option<&'a Path>,
    layers: Option<&'a Path>,
}

fn harmonize_cmd(a: &HarmonizeArgs, setup: &StageSetup, verbose: bool) -> Result<()> {
    let opts = options(&a.common, &a.shadow);
    if let (Some(input), Some(output)) = (&a.input_dir, &a.output_dir) {
        return batch(input, output, a, setup, &opts, verbose);
    }
    let (Some(bg), Some(composite), Some(mask), Some(out)) = (&a.bg, &a.composite, &a.mask, &a.out)
    else {
        bail!(
            "harmonize needs --bg, --composite, --mask and --out (or --input-dir and --output-dir)"
        );
    };
    let job = Job {
        bg,
        composite,
        mask,
        out,
        light_json: a.light_json.as_deref(),
        layers: a.layers.as_deref(),
    };
    run_job(&job, &a.light, &a.albedo, setup, &opts, verbose)
}

fn run_job(
    job: &Job<'_>,
    light: &LightArgs,
    albedo: &AlbedoArgs,
    setup: &StageSetup,
    opts: &Options,
    verbose: bool,
) -> Result<()> {
    let mut inputs = vec![job.bg, job.composite, job.mask];
    inputs.extend(records(light, albedo));
    check_output(job.out, &inputs)?;
    if let Some(l) = job.light_json {
        check_destination(l, &inputs)?;
    }
    if let Some(dir) = job.layers {
        let outputs: Vec<&Path> = std::iter::once(job.out).chain(job.light_json).collect();
        check_layers(dir, &inputs, &outputs)?;
    }
    let t0 = Instant::now();
    let bg = load_raster(job.bg, opts.limits)?;
    let composite = load_raster(job.composite, opts.limits)?;
    let mask = load_mask(job.mask, opts.limits)?;
    check_mask(&mask, composite.width(), composite.height(), job.mask)?;
    let outputs = (job.out, job.light_json, job.layers);
    harmonize_and_write(
        &bg, &composite, &mask, outputs, light, albedo, setup, opts, verbose, t0,
    )
}

/// Runs the pipeline on decoded inputs, writes `(out, light_json, layers)`,
/// and reports stages, light and timings when `verbose`. `t0` is when decoding began.
#[allow(clippy::too_many_arguments)]
fn harmonize_and_write(
    bg: &Raster,
    composite: &Raster,
    mask: &relight::buffer::Plane,
    (out, light_json, layers): (&Path, Option<&Path>, Option<&Path>),
    light: &LightArgs,
    albedo: &AlbedoArgs,
    setup: &StageSetup,
    opts: &Options,
    verbose: bool,
    t0: Instant,
) -> Result<()> {
    let t_decode = t0.elapsed();
    let stages = &setup.stages;
    let h = harmonize(
        stages,
        bg,
        composite,
        mask,
        light_override(light)?,
        albedo_mode(albedo)?,
        opts,
    )?;
    let t_run = t0.elapsed();
    print_warnings(setup);
    finish(&h, stages, out, light_json, layers, opts)?;
    if verbose {
        report(
            &h,
            stages,
            t_decode.as_secs_f64(),
            t_run.as_secs_f64(),
            t0.elapsed().as_secs_f64(),
        );
    }
    Ok(())
}

fn finish(
    h: &Harmonization,
    stages: &Stages,
    out: &Path,
    light_json: Option<&Path>,
    layers: Option<&Path>,
    opts: &Options,
) -> Result<()> {
    for w in &h.scene.warnings {
        eprintln!("relight: warning: {w}");
    }
    match &h.shadow_skipped {
        Some(e @ relight::shadow::NoShadow::NoGround(_)) => eprintln!(
            "relight: warning: {e}: no shadow (--shadow on casts one on an assumed floor)"
        ),
        Some(e) => eprintln!("relight: warning: {e}: no shadow"),
        None => {}
    }
    save_raster(&h.composite, out, opts.transfer)?;
    if let Some(l) = light_json {
        save_json(&h.light.to_json(), l)?;
    }
    if let Some(dir) = layers {
        h.write_layers(dir, stages)?;
    }
    Ok(())
}

fn report(h: &Harmonization, stages: &Stages, decode_s: f64, run_s: f64, total_s: f64) {
    let l = h.light.to_json();
    eprintln!("stages: {stages:?}");
    eprintln!(
        "light: direction [{:.3}, {:.3}, {:.3}] strength {:.3} ambient {:.3}{}, {}",
        l.direction[0],
        l.direction[1],
        l.direction[2],
        l.strength,
        l.ambient,
        h.scene
            .fit
            .map_or(String::from(" (default: fit failed)"), |f| format!(
                " (fit over {} px, rms {:.4})",
                f.valid_pixels, f.rms
            )),
        match h.light_origin {
            relight::light::LightOrigin::Estimated => "estimated",
            relight::light::LightOrigin::Set => "set by --light/--strength/--ambient",
        }
    );
    eprintln!("albedo edit: {:?}", h.relit.edit);
    match &h.shadow {
        Some(s) => eprintln!(
            "shadow: {}x{} px at ({}, {})",
            s.extent.width, s.extent.height, s.extent.x, s.extent.y
        ),
        None => eprintln!("shadow: none"),
    }
    eprintln!(
        "crop {}x{} at ({}, {}), working {}x{}",
        h.object.rect.width,
        h.object.rect.height,
        h.object.rect.x,
        h.object.rect.y,
        h.object.image.width,
        h.object.image.height
    );
    eprintln!(
        "time: decode {decode_s:.3} s, pipeline {:.3} s, total with writing {total_s:.3} s",
        run_s - decode_s
    );
}

fn batch(
    input: &Path,
    output: &Path,
    a: &HarmonizeArgs,
    setup: &StageSetup,
    opts: &Options,
    verbose: bool,
) -> Result<()> {
    let entries = std::fs::read_dir(input).map_err(|io| Error::Read {
        path: input.to_owned(),
        io,
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!("no subfolders to harmonize: {}", input.display());
    }
    std::fs::create_dir_all(output).map_err(|e| Error::Write {
        path: output.to_owned(),
        reason: e.to_string(),
    })?;
    let mut failed = 0usize;
    for dir in &dirs {
        let name = dir
            .file_name()
            .map_or_else(|| "unnamed".into(), |n| n.to_string_lossy().into_owned());
        let result = (|| -> Result<()> {
            let find = |stem: &'static str| {
                find_image(dir, stem).ok_or_else(|| Error::MissingInput {
                    path: dir.join(stem),
                    what: stem,
                })
            };
            let (bg, composite, mask) = (find("bg")?, find("composite")?, find("mask")?);
            let out = output.join(format!("{name}.png"));
            let light_json = output.join(format!("{name}.light.json"));
            let job = Job {
                bg: &bg,
                composite: &composite,
                mask: &mask,
                out: &out,
                light_json: Some(&light_json),
                layers: None,
            };
            run_job(&job, &a.light, &a.albedo, setup, opts, verbose)
        })();
        match result {
            Ok(()) => {
                if verbose {
                    eprintln!("relight: done: {}", dir.display());
                }
            }
            Err(e) => {
                failed += 1;
                eprintln!("relight: {}", format!("{e:#}").replace('\n', " "));
            }
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} folders failed: {}",
            dirs.len(),
            input.display()
        );
    }
    Ok(())
}

fn compose_cmd(a: &ComposeArgs, setup: &StageSetup, verbose: bool) -> Result<()> {
    let opts = options(&a.common, &a.shadow);
    let mut inputs: Vec<&Path> = vec![&a.bg, &a.fg];
    if let Some(m) = &a.mask {
        inputs.push(m);
    }
    inputs.extend(records(&a.light, &a.albedo));
    check_output(&a.out, &inputs)?;
    if let Some(l) = &a.light_json {
        check_destination(l, &inputs)?;
    }
    if let Some(dir) = &a.layers {
        let outputs: Vec<&Path> = std::iter::once(a.out.as_path())
            .chain(a.light_json.as_deref())
            .collect();
        check_layers(dir, &inputs, &outputs)?;
    }
    let t0 = Instant::now();
    let bg = load_raster(&a.bg, opts.limits)?;
    let fg = load_raster(&a.fg, opts.limits)?;
    let fg_mask = match &a.mask {
        Some(m) => {
            let mask = load_mask(m, opts.limits)?;
            check_mask_of_object(&mask, &fg, m)?;
            mask
        }
        None => match fg.alpha() {
            Some(alpha) if alpha.data.iter().any(|&v| v < 1.0 - 1.0 / 255.0) => {
                check_mask_of_object(&alpha, &fg, &a.fg)?;
                alpha
            }
            _ => return Err(Error::NoMask { path: a.fg.clone() }.into()),
        },
    };
    let fg_linear = fg.to_linear(opts.transfer);
    let d = Placement::default_for(bg.width(), bg.height(), fg.width(), fg.height());
    let placement = Placement {
        center: a.at.unwrap_or(d.center),
        scale: a.scale.unwrap_or(d.scale),
    };
    let Some((composite, mask)) = paste(&bg, &fg_linear, &fg_mask, placement, opts.transfer) else {
        bail!(
            "the object at {:?} with scale {} lies wholly outside the {}x{} background: {}",
            placement.center,
            placement.scale,
            bg.width(),
            bg.height(),
            a.bg.display()
        );
    };
    check_mask(&mask, composite.width(), composite.height(), &a.fg)?;
    let outputs = (
        a.out.as_path(),
        a.light_json.as_deref(),
        a.layers.as_deref(),
    );
    harmonize_and_write(
        &bg, &composite, &mask, outputs, &a.light, &a.albedo, setup, &opts, verbose, t0,
    )
}

/// The object's own mask must match the object photo and select something.
fn check_mask_of_object(mask: &relight::buffer::Plane, fg: &Raster, path: &Path) -> Result<()> {
    match check_mask(mask, fg.width(), fg.height(), path) {
        // A mask selecting the whole object photo is fine: the object is a rectangle.
        Ok(()) | Err(Error::FullMask { .. }) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

#[allow(clippy::print_stdout)]
fn estimate_light_cmd(a: &EstimateLightArgs, setup: &StageSetup, verbose: bool) -> Result<()> {
    let opts = Options {
        transfer: transfer(a.gamma),
        ..Options::default()
    };
    let image = load_raster(&a.image, opts.limits)?;
    let stages: &Stages = &setup.stages;
    let scene = match &a.normals {
        None => analyse_scene(stages, scene_image(&image, &opts), None, no_progress)?,
        Some(np) => {
            let normals = load_normals(np, image.width(), image.height(), opts.limits)?;
            let mut scene = analyse_scene(stages, scene_image(&image, &opts), None, no_progress)?;
            let n =
                relight::resample::resize_normals(&normals, scene.image.width, scene.image.height);
            // Given normals are the user's answer to the fit's blind spot:
            // the direction is fitted to them, not read by the light stage.
            let fit = relight::light::fit_light(&scene.intrinsic.shading, &n, &scene.valid)
                .with_context(|| format!("light fit with the given normals: {}", np.display()))?;
            scene.colors = relight::pipeline::scene_light_colors(
                &scene.intrinsic,
                &n,
                &scene.valid,
                &fit.light,
            );
            scene.normals = n;
            scene.fit = Some(fit);
            scene.light = fit.light.with_colors(scene.colors);
            scene
        }
    };
    print_warnings(setup);
    for w in &scene.warnings {
        eprintln!("relight: warning: {w}");
    }
    let l = scene.light.to_json();
    if a.json {
        println!("{}", serde_json::to_string(&l)?);
    } else {
        println!(
            "direction {:.4} {:.4} {:.4}\nstrength {:.4}\nambient {:.4}\ncolor {:.4} {:.4} {:.4}\nambient_color {:.4} {:.4} {:.4}",
            l.direction[0],
            l.direction[1],
            l.direction[2],
            l.strength,
            l.ambient,
            l.color[0],
            l.color[1],
            l.color[2],
            l.ambient_color[0],
            l.ambient_color[1],
            l.ambient_color[2]
        );
    }
    if verbose {
        if let Some(f) = scene.fit {
            eprintln!(
                "fit over {} pixels, rms {:.4}; normals: {}; light: {}",
                f.valid_pixels,
                f.rms,
                stages.normals.name(),
                stages.light.name()
            );
        }
    }
    Ok(())
}

/// Reads a normals image storing `(n + 1) / 2` linearly; it must be `w x h`.
fn load_normals(
    path: &Path,
    w: usize,
    h: usize,
    limits: Limits,
) -> Result<relight::buffer::Normals> {
    let img = relight::decode::decode_image(path, limits)?.to_rgb32f();
    if (img.width() as usize, img.height() as usize) != (w, h) {
        bail!(
            "normals are {}x{} but the image is {w}x{h}: {}",
            img.width(),
            img.height(),
            path.display()
        );
    }
    let data = img
        .pixels()
        .map(|p| {
            Vec3::new(p.0[0] * 2.0 - 1.0, p.0[1] * 2.0 - 1.0, p.0[2] * 2.0 - 1.0)
                .normalize_or(Vec3::Z)
        })
        .collect();
    relight::buffer::Normals::from_vec(w, h, data)
        .with_context(|| format!("normals buffer: {}", path.display()))
}
