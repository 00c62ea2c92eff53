// The live preview of one pane (relight's `gui::gpu_preview`): the same
// per-pixel maths as `gui::render::Relighter::at`, `preview_scaled` and
// `darken` on the CPU, with the same 8-bit sRGB rounding at each step, so
// the two paths agree within one code value.

struct U {
    // The region's top-left on the framebuffer (px), framebuffer px per display px (x, y).
    screen: vec4<f32>,
    // The display region drawn: x, y, width, height (display px).
    region: vec4<f32>,
    // The object's crop in display px.
    crop: vec4<f32>,
    // Light direction times strength, and the ambient term.
    light: vec4<f32>,
    // Direct colour (unit luminance); w: 1 when both colours are white.
    direct: vec4<f32>,
    // Ambient colour (unit luminance); w: the display gain of shading.
    ambient: vec4<f32>,
    // The shadow grid's display rect, and the part of it that darkens.
    shadow_rect: vec4<f32>,
    shadow_extent: vec4<f32>,
    // x: what to show (0 composite, 1 shading shown, 2 Lambertian, 3 shadow),
    // y: refined shading given, z: shadow given, w: the target is an sRGB format.
    flags: vec4<u32>,
    // x: the shadow's matte threshold.
    misc: vec4<f32>,
};

// Harmonized albedo RGB, mask.
@group(0) @binding(0) var t_alb: texture_2d<f32>;
// Normal xyz, the crop's own shading.
@group(0) @binding(1) var t_geo: texture_2d<f32>;
// The crop's own linear pixel.
@group(0) @binding(2) var t_img: texture_2d<f32>;
// The crop's shading colour (white without one).
@group(0) @binding(3) var t_tint: texture_2d<f32>;
// The refined shading (1x1 when none).
@group(0) @binding(4) var t_ref: texture_2d<f32>;
// The background's display codes: composite RGB, shading grey.
@group(0) @binding(5) var t_base: texture_2d<f32>;
// The shadow grid: darkening RGB, matte (1x1 when none).
@group(0) @binding(6) var t_shadow: texture_2d<f32>;

@group(1) @binding(0) var<uniform> u: U;

const LUM: vec3<f32> = vec3<f32>(0.2126, 0.7152, 0.0722);

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle over the whole viewport (the callback's rect).
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
}

// Linear light to its 8-bit sRGB code (0..255, rounded), through the same
// 16384 input steps as the CPU's `SrgbLut`.
fn enc(v: f32) -> f32 {
    var x = clamp(v, 0.0, 1.0);
    if !(x >= 0.0) {
        x = 0.0; // NaN
    }
    x = floor(x * 16383.0 + 0.5) / 16383.0;
    let s = select(1.055 * pow(x, 1.0 / 2.4) - 0.055, 12.92 * x, x <= 0.0031308);
    return floor(s * 255.0 + 0.5);
}

// An 8-bit sRGB code to linear light.
fn dec(c: f32) -> f32 {
    let s = c / 255.0;
    return select(pow((s + 0.055) / 1.055, 2.4), s / 12.92, s <= 0.04045);
}

fn shown(codes: vec3<f32>) -> vec4<f32> {
    if u.flags.w == 1u {
        return vec4<f32>(dec(codes.r), dec(codes.g), dec(codes.b), 1.0);
    }
    return vec4<f32>(codes / 255.0, 1.0);
}

// The shadow's darkening at display pixel d (bilinear over the grid's
// cells with a matte, like `ShadowLayer::for_each_in_row`); w: whether it reaches.
fn shadow_at(d: vec2<f32>) -> vec4<f32> {
    let e = u.shadow_extent;
    if d.x < e.x || d.y < e.y || d.x >= e.x + e.z || d.y >= e.y + e.w {
        return vec4<f32>(0.0);
    }
    let r = u.shadow_rect;
    let dims = vec2<f32>(textureDimensions(t_shadow));
    let s = dims / max(r.zw, vec2<f32>(1.0));
    let g = (d - r.xy + 0.5) * s - 0.5;
    let g0 = floor(g);
    let f = g - g0;
    let hi = dims - 1.0;
    let i0 = vec2<i32>(clamp(g0, vec2<f32>(0.0), hi));
    let i1 = vec2<i32>(clamp(g0 + 1.0, vec2<f32>(0.0), hi));
    let taps = array<vec4<f32>, 4>(
        textureLoad(t_shadow, vec2<i32>(i0.x, i0.y), 0),
        textureLoad(t_shadow, vec2<i32>(i1.x, i0.y), 0),
        textureLoad(t_shadow, vec2<i32>(i0.x, i1.y), 0),
        textureLoad(t_shadow, vec2<i32>(i1.x, i1.y), 0),
    );
    let w = array<f32, 4>((1.0 - f.x) * (1.0 - f.y), f.x * (1.0 - f.y), (1.0 - f.x) * f.y, f.x * f.y);
    var matte = 0.0;
    var out = vec3<f32>(0.0);
    for (var k = 0; k < 4; k++) {
        if taps[k].w > 0.0 {
            matte += w[k] * taps[k].w;
            out += w[k] * taps[k].xyz;
        }
    }
    return vec4<f32>(out, select(0.0, 1.0, matte >= u.misc.x));
}

@fragment
fn fs_main(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {
    // The display pixel this fragment shows (nearest, as the CPU preview samples).
    let rel = floor((p.xy - u.screen.xy) / u.screen.zw);
    let d = u.region.xy + clamp(rel, vec2<f32>(0.0), u.region.zw - 1.0);
    let base = textureLoad(t_base, vec2<i32>(d), 0) * 255.0;
    var comp = round(base.rgb);
    var shade = round(base.a);
    var lamb = shade;
    var a = 0.0;
    let c = d - u.crop.xy;
    if all(c >= vec2<f32>(0.0)) && all(c < u.crop.zw) {
        let ci = vec2<i32>(c);
        let alb = textureLoad(t_alb, ci, 0);
        let geo = textureLoad(t_geo, ci, 0);
        a = alb.w;
        let dd = max(dot(geo.xyz, u.light.xyz), 0.0);
        let sl = a * (dd + u.light.w) + (1.0 - a) * geo.w;
        var s = sl;
        if u.flags.y == 1u {
            s = textureLoad(t_ref, ci, 0).r;
        }
        var px: vec3<f32>;
        if a <= 0.0 {
            px = textureLoad(t_img, ci, 0).rgb;
        } else {
            var t = vec3<f32>(1.0);
            if u.direct.w < 0.5 {
                let sum = dd + u.light.w;
                if sum > 1e-8 {
                    t = (u.direct.rgb * dd + u.ambient.rgb * u.light.w) / sum;
                }
            }
            let own = textureLoad(t_tint, ci, 0).rgb;
            px = alb.rgb * s * (a * t + (1.0 - a) * own);
        }
        comp = vec3<f32>(enc(px.r), enc(px.g), enc(px.b));
        let gl = enc(sl * u.ambient.w);
        var g = gl;
        if u.flags.y == 1u {
            g = enc(s * u.ambient.w);
        }
        if a > 0.0 {
            shade = g;
            lamb = gl;
        }
    }
    var shadow = 255.0;
    if u.flags.z == 1u && a < 1.0 {
        let sh = shadow_at(d);
        if sh.w > 0.0 {
            let f = 1.0 - (1.0 - a) * sh.xyz;
            let fl = dot(f, LUM);
            comp = vec3<f32>(enc(dec(comp.r) * f.r), enc(dec(comp.g) * f.g), enc(dec(comp.b) * f.b));
            shade = enc(dec(shade) * fl);
            lamb = enc(dec(lamb) * fl);
            shadow = enc(fl);
        }
    }
    switch u.flags.x {
        case 0u: {
            return shown(comp);
        }
        case 1u: {
            return shown(vec3<f32>(shade));
        }
        case 2u: {
            return shown(vec3<f32>(lamb));
        }
        default: {
            return shown(vec3<f32>(shadow));
        }
    }
}
