//! One step of each pixel evolution (paper Table 2, Atari row) on an 84×84×1 frame (and
//! ImageRotate on 84×84×3 too). Goal: ≤ 100 µs each.
//!
//! `cargo bench --bench pixel_ops`
use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Env, Image, Obs};
use serl_evolutions::pixel::{
    Distractors, ImageRotate, MapMode, PatchMask, PatchReveal, PatchSelect, PixelLinearMap,
};
use serl_evolutions::{Context, Evolution, ImageLayout, Layout};
use std::hint::black_box;

fn frame(h: usize, w: usize, c: usize) -> Obs {
    let data = (0..h * w * c)
        .map(|i| ((i * 7 + i / (w * c) * 3) % 251) as u8)
        .collect();
    Obs::Image(Image {
        height: h,
        width: w,
        channels: c,
        data,
    })
}

fn bench_op(c: &mut Criterion, name: &str, env: &dyn Env, op: &mut dyn Evolution, x: &Obs) {
    let mut rng = StdRng::seed_from_u64(1);
    c.bench_function(name, |b| {
        b.iter(|| {
            black_box(
                op.apply(black_box(x), Context { env, raw: x }, &mut rng)
                    .unwrap(),
            )
        })
    });
}

fn pixel_ops(c: &mut Criterion) {
    // A stand-in simulator for `Context::env`; the pixel operators never read it.
    let env = serl_envs::make("hopper").unwrap();
    let env = env.as_ref();
    let rng = &mut StdRng::seed_from_u64(0);
    let l1 = Layout::Image(ImageLayout::new(84, 84, 1, (4, 4)));
    let l3 = Layout::Image(ImageLayout::new(84, 84, 3, (4, 4)));
    let (x1, x3) = (frame(84, 84, 1), frame(84, 84, 3));

    let mut mask = PatchMask::new(&l1, PatchSelect::Count(4), rng).unwrap();
    let mut reveal = PatchReveal::new(mask.output(), PatchSelect::Count(2), rng).unwrap();
    bench_op(c, "patch-mask 84x84x1 (4 of 16)", env, &mut mask, &x1);
    bench_op(c, "patch-reveal 84x84x1 (2 of 4)", env, &mut reveal, &x1);

    let mut dis = Distractors::new(&l1, 3, 6, 2.0, rng).unwrap();
    bench_op(c, "distractors 84x84x1 (3 of 6x6)", env, &mut dis, &x1);

    let mut rot1 = ImageRotate::new(&l1, 30.0, 5.0, 1.0, rng).unwrap();
    let mut rot3 = ImageRotate::new(&l3, 30.0, 5.0, 1.0, rng).unwrap();
    bench_op(c, "image-rotate 84x84x1", env, &mut rot1, &x1);
    bench_op(c, "image-rotate 84x84x3", env, &mut rot3, &x3);

    let mut lin_pp =
        PixelLinearMap::new(&l1, MapMode::PerPixel, (0.8, 1.2), (-10.0, 10.0), 2.0, rng).unwrap();
    let mut lin_patch =
        PixelLinearMap::new(&l1, MapMode::PerPatch, (0.8, 1.2), (-10.0, 10.0), 2.0, rng).unwrap();
    let mut lin_clean =
        PixelLinearMap::new(&l1, MapMode::PerPixel, (0.8, 1.2), (-10.0, 10.0), 0.0, rng).unwrap();
    bench_op(
        c,
        "pixel-linear-map 84x84x1 per-pixel, noise 2",
        env,
        &mut lin_pp,
        &x1,
    );
    bench_op(
        c,
        "pixel-linear-map 84x84x1 per-patch, noise 2",
        env,
        &mut lin_patch,
        &x1,
    );
    bench_op(
        c,
        "pixel-linear-map 84x84x1 per-pixel, no noise",
        env,
        &mut lin_clean,
        &x1,
    );
}

criterion_group!(benches, pixel_ops);
criterion_main!(benches);
