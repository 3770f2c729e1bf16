//! Pixel evolutions (paper appendix B.2, Table 2, Atari row): PatchMask, PatchReveal, Distractors,
//! ImageRotate, PixelLinearMap — on synthetic frames.
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Env, Image, Obs};
use serl_evolutions::pixel::{
    Distractors, ImageRotate, MapMode, PatchMask, PatchReveal, PatchSelect, PixelLinearMap,
};
use serl_evolutions::{Context, EvoError, Evolution, ImageLayout, Layout, Segment};

thread_local! {
    /// A stand-in simulator for `Context::env`; the pixel operators never read it.
    static ENV: Box<dyn Env> = serl_envs::make("hopper").unwrap();
}

fn layout(h: usize, w: usize, c: usize, grid: (usize, usize)) -> Layout {
    Layout::Image(ImageLayout::new(h, w, c, grid))
}

fn img(l: &Layout) -> &ImageLayout {
    match l {
        Layout::Image(i) => i,
        Layout::Vector(_) => panic!("not an image layout"),
    }
}

fn frame(h: usize, w: usize, c: usize, f: impl Fn(usize, usize, usize) -> u8) -> Obs {
    let mut data = Vec::with_capacity(h * w * c);
    for y in 0..h {
        for x in 0..w {
            for ch in 0..c {
                data.push(f(y, x, ch));
            }
        }
    }
    Obs::Image(Image {
        height: h,
        width: w,
        channels: c,
        data,
    })
}

/// A checkerboard-and-gradient frame with no zero value.
fn checker(h: usize, w: usize, c: usize) -> Obs {
    frame(h, w, c, |y, x, ch| {
        (1 + ((x / 4 + y / 4) % 2) * 120 + (x + 2 * y + 37 * ch) % 100) as u8
    })
}

/// A smooth frame (for interpolation tests).
fn smooth(h: usize, w: usize, c: usize) -> Obs {
    frame(h, w, c, |y, x, ch| {
        let (y, x) = (y as f64, x as f64);
        let v = 128.0
            + 60.0 * (x / 9.0 + ch as f64).sin() * (y / 11.0).cos()
            + 30.0 * ((x + y) / 17.0).sin();
        v.round() as u8
    })
}

fn data(o: &Obs) -> &[u8] {
    &o.as_image().expect("an image").data
}

fn run(op: &mut dyn Evolution, x: &Obs, raw: &Obs, rng: &mut StdRng) -> Result<Obs, EvoError> {
    ENV.with(|env| {
        op.apply(
            x,
            Context {
                env: env.as_ref(),
                raw,
            },
            rng,
        )
    })
}

fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// Patch of pixel (y, x) in `l`.
fn patch_of(l: &ImageLayout, y: usize, x: usize) -> usize {
    (0..l.hidden.len())
        .find(|&p| {
            let (y0, y1, x0, x1) = l.patch_rect(p);
            (y0..y1).contains(&y) && (x0..x1).contains(&x)
        })
        .expect("every pixel is in a patch")
}

// ---------------------------------------------------------------------------------------------
// PatchMask / PatchReveal

proptest! {
    /// The mask zeroes exactly the named patches and leaves every other value as it was.
    #[test]
    fn mask_hides_exactly_the_named_patches(
        h in 4usize..40, w in 4usize..40, c in prop::sample::select(vec![1usize, 3]),
        rows in 1usize..5, cols in 1usize..5, pick in prop::collection::vec(any::<bool>(), 16),
    ) {
        let l = layout(h, w, c, (rows, cols));
        let n = rows * cols;
        let idx: Vec<usize> = (0..n).filter(|&p| pick[p]).collect();
        prop_assume!(!idx.is_empty());
        let mut op = PatchMask::new(&l, PatchSelect::Indices(idx.clone()), &mut rng(0)).unwrap();
        prop_assert_eq!(op.masked(), &idx[..]);
        let out_l = img(op.output()).clone();
        for p in 0..n {
            prop_assert_eq!(out_l.hidden[p], idx.contains(&p));
        }
        let x = checker(h, w, c);
        let y = run(&mut op, &x, &x, &mut rng(1)).unwrap();
        let (xd, yd) = (data(&x), data(&y));
        prop_assert_eq!(yd.len(), xd.len());
        for yy in 0..h {
            for xx in 0..w {
                let hidden = idx.contains(&patch_of(&out_l, yy, xx));
                for ch in 0..c {
                    let i = (yy * w + xx) * c + ch;
                    if hidden {
                        prop_assert_eq!(yd[i], 0, "pixel ({}, {}) should be hidden", yy, xx);
                    } else {
                        prop_assert_eq!(yd[i], xd[i], "pixel ({}, {}) should be untouched", yy, xx);
                    }
                }
            }
        }
    }

    /// Count selection: the same seed picks the same patches, always `k` distinct visible ones.
    #[test]
    fn mask_count_is_deterministic_per_seed(seed in any::<u64>(), k in 1usize..=16, pre in prop::collection::vec(any::<bool>(), 16)) {
        let mut l = ImageLayout::new(84, 84, 1, (4, 4));
        l.hidden = pre.clone();
        let visible = pre.iter().filter(|h| !**h).count();
        let l = Layout::Image(l);
        let a = PatchMask::new(&l, PatchSelect::Count(k), &mut rng(seed));
        let b = PatchMask::new(&l, PatchSelect::Count(k), &mut rng(seed));
        if k > visible {
            prop_assert!(matches!(a, Err(EvoError::Invalid { .. })), "k = {}", k);
            return Ok(());
        }
        let (a, b) = (a.unwrap(), b.unwrap());
        prop_assert_eq!(a.masked(), b.masked());
        prop_assert_eq!(a.masked().len(), k);
        for &p in a.masked() {
            prop_assert!(!pre[p], "patch {} was already hidden", p);
        }
        prop_assert_eq!(img(a.output()).hidden.iter().filter(|h| **h).count(), 16 - visible + k);
    }

    /// Reveal: exactly the revealed patches show the raw frame; the rest is the input, unchanged.
    #[test]
    fn reveal_restores_raw_content_of_exactly_those_patches(
        seed in any::<u64>(), hide in 1usize..=16, show_frac in 0.0f64..1.0, c in prop::sample::select(vec![1usize, 3]),
    ) {
        let l = layout(84, 84, c, (4, 4));
        let raw = checker(84, 84, c);
        let mut mask = PatchMask::new(&l, PatchSelect::Count(hide), &mut rng(seed)).unwrap();
        let show = ((hide as f64 * show_frac) as usize).max(1);
        let mut rev = PatchReveal::new(mask.output(), PatchSelect::Count(show), &mut rng(seed ^ 1)).unwrap();
        prop_assert_eq!(rev.revealed().len(), show);
        for &p in rev.revealed() {
            prop_assert!(mask.masked().contains(&p));
            prop_assert!(!img(rev.output()).hidden[p]);
        }
        // The input of the reveal differs from raw everywhere (as after other evolutions).
        let masked = run(&mut mask, &raw, &raw, &mut rng(0)).unwrap();
        let x = Obs::Image(Image { data: data(&masked).iter().map(|v| v.wrapping_add(7)).collect(), ..masked.as_image().unwrap().clone() });
        let y = run(&mut rev, &x, &raw, &mut rng(0)).unwrap();
        let li = img(rev.input()).clone();
        for yy in 0..84 {
            for xx in 0..84 {
                let shown = rev.revealed().contains(&patch_of(&li, yy, xx));
                for ch in 0..c {
                    let i = (yy * 84 + xx) * c + ch;
                    let want = if shown { data(&raw)[i] } else { data(&x)[i] };
                    prop_assert_eq!(data(&y)[i], want);
                }
            }
        }
    }
}

#[test]
fn mask_count_differs_across_seeds() {
    let l = layout(84, 84, 1, (4, 4));
    let picks: std::collections::BTreeSet<Vec<usize>> = (0..20)
        .map(|s| {
            PatchMask::new(&l, PatchSelect::Count(4), &mut rng(s))
                .unwrap()
                .masked()
                .to_vec()
        })
        .collect();
    // 1820 possible selections: 20 seeds give (almost) all different ones.
    assert!(picks.len() >= 18, "{} distinct selections", picks.len());
}

#[test]
fn masks_compose_and_refuse_hidden_patches() {
    let l = layout(84, 84, 1, (4, 4));
    let mut a = PatchMask::new(&l, PatchSelect::Indices(vec![0, 5]), &mut rng(0)).unwrap();
    let mut b = PatchMask::new(a.output(), PatchSelect::Indices(vec![15]), &mut rng(0)).unwrap();
    assert!(matches!(
        PatchMask::new(a.output(), PatchSelect::Indices(vec![5]), &mut rng(0)),
        Err(EvoError::Invalid { .. })
    ));
    let x = checker(84, 84, 1);
    let y = run(&mut a, &x, &x, &mut rng(0)).unwrap();
    let z = run(&mut b, &y, &x, &mut rng(0)).unwrap();
    let out = img(b.output());
    assert_eq!(out.hidden.iter().filter(|h| **h).count(), 3);
    assert_eq!(out.history.len(), 2);
    for p in [0, 5, 15] {
        let (y0, y1, x0, x1) = out.patch_rect(p);
        for yy in y0..y1 {
            assert!(data(&z)[yy * 84 + x0..yy * 84 + x1].iter().all(|v| *v == 0));
        }
    }
    // The second mask also blacks out the patches hidden earlier, even if its input shows them.
    let z2 = run(&mut b, &x, &x, &mut rng(0)).unwrap();
    assert_eq!(z2, z);
    assert_eq!(data(&z).iter().filter(|v| **v == 0).count(), 3 * 21 * 21);
}

#[test]
fn reveal_errors() {
    let l = layout(84, 84, 1, (4, 4));
    // Nothing hidden: nothing to reveal.
    for sel in [PatchSelect::Count(1), PatchSelect::Indices(vec![0])] {
        let e = PatchReveal::new(&l, sel, &mut rng(0)).err().unwrap();
        assert!(
            matches!(
                e,
                EvoError::Invalid {
                    op: "patch-reveal",
                    ..
                }
            ),
            "{e}"
        );
    }
    let m = PatchMask::new(&l, PatchSelect::Indices(vec![2, 3]), &mut rng(0)).unwrap();
    assert!(PatchReveal::new(m.output(), PatchSelect::Count(3), &mut rng(0)).is_err());
    assert!(PatchReveal::new(m.output(), PatchSelect::Indices(vec![1]), &mut rng(0)).is_err());
    assert!(PatchReveal::new(m.output(), PatchSelect::Indices(vec![16]), &mut rng(0)).is_err());
    assert!(PatchReveal::new(m.output(), PatchSelect::Indices(vec![]), &mut rng(0)).is_err());
    let mut r =
        PatchReveal::new(m.output(), PatchSelect::Indices(vec![3, 3]), &mut rng(0)).unwrap();
    assert_eq!(r.revealed(), &[3]);
    assert_eq!(img(r.output()).hidden.iter().filter(|h| **h).count(), 1);
    // The raw frame must be an image of the same size.
    let x = checker(84, 84, 1);
    assert!(matches!(
        run(&mut r, &x, &Obs::Vector(vec![0.0; 3]), &mut rng(0)),
        Err(EvoError::ObsKind { .. })
    ));
    assert!(matches!(
        run(&mut r, &x, &checker(84, 84, 3), &mut rng(0)),
        Err(EvoError::Invalid { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Distractors

fn distractor_frames(seed: u64, steps: usize) -> Vec<Obs> {
    let l = layout(84, 84, 1, (4, 4));
    let mut op = Distractors::new(&l, 3, 6, 2.0, &mut rng(seed)).unwrap();
    let x = frame(84, 84, 1, |_, _, _| 0);
    (0..steps)
        .map(|_| run(&mut op, &x, &x, &mut rng(99)).unwrap())
        .collect()
}

#[test]
fn distractors_are_deterministic_per_seed_and_differ_across_seeds() {
    assert_eq!(distractor_frames(7, 20), distractor_frames(7, 20));
    assert_ne!(distractor_frames(7, 20), distractor_frames(8, 20));
}

#[test]
fn distractors_move_between_steps() {
    let f = distractor_frames(3, 30);
    for w in f.windows(2) {
        assert_ne!(w[0], w[1]);
    }
}

#[test]
fn distractors_draw_filled_squares_over_the_input() {
    let l = layout(84, 84, 3, (4, 4));
    let mut op = Distractors::new(&l, 2, 5, 3.0, &mut rng(11)).unwrap();
    let x = checker(84, 84, 3);
    for _ in 0..10 {
        let y = run(&mut op, &x, &x, &mut rng(0)).unwrap();
        let pos = op.positions();
        let inside = |yy: usize, xx: usize| {
            pos.iter()
                .any(|&(px, py)| (px..px + 5).contains(&xx) && (py..py + 5).contains(&yy))
        };
        for yy in 0..84 {
            for xx in 0..84 {
                let i = (yy * 84 + xx) * 3;
                let (a, b) = (&data(&x)[i..i + 3], &data(&y)[i..i + 3]);
                if inside(yy, xx) {
                    assert!(
                        b[0] >= 128 && b[0] == b[1] && b[1] == b[2],
                        "{b:?} at ({yy}, {xx})"
                    );
                } else {
                    assert_eq!(a, b, "({yy}, {xx}) changed");
                }
            }
        }
    }
}

#[test]
fn distractor_reset_redraws_positions() {
    let l = layout(84, 84, 1, (4, 4));
    let mut op = Distractors::new(&l, 4, 6, 1.0, &mut rng(0)).unwrap();
    let before = op.positions();
    op.reset(&mut rng(1));
    assert_ne!(op.positions(), before);
    op.reset(&mut rng(0));
    let again = op.positions();
    op.reset(&mut rng(0));
    assert_eq!(op.positions(), again);
}

proptest! {
    /// Whatever the speed and size, the objects stay inside the frame and the frame keeps its size.
    #[test]
    fn distractors_stay_inside(
        seed in any::<u64>(), count in 1usize..6, size in 1usize..=20, speed in prop_oneof![0.0f64..10.0, 10.0f64..1e6],
        h in 20usize..60, w in 20usize..60,
    ) {
        let l = layout(h, w, 1, (2, 2));
        let mut op = Distractors::new(&l, count, size, speed, &mut rng(seed)).unwrap();
        let x = frame(h, w, 1, |_, _, _| 0);
        for _ in 0..25 {
            let y = run(&mut op, &x, &x, &mut rng(0)).unwrap();
            prop_assert_eq!(data(&y).len(), h * w);
            for (px, py) in op.positions() {
                prop_assert!(px + size <= w && py + size <= h, "({}, {}) size {}", px, py, size);
            }
            // Every object is drawn whole: at least size² lit pixels.
            prop_assert!(data(&y).iter().filter(|v| **v > 0).count() >= size * size);
        }
    }

    /// Same seed, same frames.
    #[test]
    fn distractors_deterministic(seed in any::<u64>(), speed in 0.0f64..8.0) {
        let l = layout(84, 84, 1, (4, 4));
        let mut a = Distractors::new(&l, 3, 5, speed, &mut rng(seed)).unwrap();
        let mut b = Distractors::new(&l, 3, 5, speed, &mut rng(seed)).unwrap();
        let x = checker(84, 84, 1);
        for _ in 0..10 {
            prop_assert_eq!(run(&mut a, &x, &x, &mut rng(0)).unwrap(), run(&mut b, &x, &x, &mut rng(5)).unwrap());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// ImageRotate

#[test]
fn rotation_angle_is_drawn_in_range() {
    let l = layout(84, 84, 1, (4, 4));
    let mut seen = std::collections::BTreeSet::new();
    for s in 0..200 {
        let a = ImageRotate::new(&l, 30.0, 5.0, 1.0, &mut rng(s))
            .unwrap()
            .angle_deg();
        assert!((25.0..=35.0).contains(&a), "{a}");
        let b = ImageRotate::new(&l, 30.0, 5.0, -1.0, &mut rng(s))
            .unwrap()
            .angle_deg();
        assert!((-35.0..=-25.0).contains(&b), "{b}");
        assert_eq!(a, -b);
        seen.insert(a.to_bits());
    }
    assert!(seen.len() > 190);
    let r = ImageRotate::new(&l, 30.0, 5.0, 1.0, &mut rng(0)).unwrap();
    assert!(
        r.describe().contains(&format!("{:+.2}", r.angle_deg())),
        "{}",
        r.describe()
    );
    assert_eq!(
        ImageRotate::new(&l, 30.0, 0.0, 1.0, &mut rng(0))
            .unwrap()
            .angle_deg(),
        30.0
    );
}

/// Mean and largest absolute error of a +θ, −θ round trip of `x` over the disc of radius `r`
/// about the centre.
fn round_trip_error(x: &Obs, seed: u64, r: f64) -> (f64, f64) {
    let i = x.as_image().unwrap();
    let (h, w, c) = (i.height, i.width, i.channels);
    let l = layout(h, w, c, (4, 4));
    let mut fwd = ImageRotate::new(&l, 30.0, 5.0, 1.0, &mut rng(seed)).unwrap();
    let mut back = ImageRotate::new(fwd.output(), fwd.angle_deg(), 0.0, -1.0, &mut rng(0)).unwrap();
    assert_eq!(back.angle_deg(), -fwd.angle_deg());
    let y = run(&mut fwd, x, x, &mut rng(0)).unwrap();
    assert_ne!(&y, x);
    let z = run(&mut back, &y, x, &mut rng(0)).unwrap();
    let (mut sum, mut worst, mut n) = (0.0, 0.0f64, 0usize);
    for yy in 0..h {
        for xx in 0..w {
            let (dy, dx) = (yy as f64 - h as f64 / 2.0, xx as f64 - w as f64 / 2.0);
            if dy.hypot(dx) <= r {
                for ch in 0..c {
                    let i = (yy * w + xx) * c + ch;
                    let e = (f64::from(data(&z)[i]) - f64::from(data(x)[i])).abs();
                    sum += e;
                    worst = worst.max(e);
                    n += 1;
                }
            }
        }
    }
    (sum / n as f64, worst)
}

#[test]
fn rotation_round_trip_recovers_the_centre() {
    // Measured on the disc of radius 30 about the centre (the inscribed disc has radius 42), over
    // seeds 0..5: smooth frame, mean abs error 0.068–0.086 grey levels (largest single error 1);
    // 4-pixel checkerboard (sharp edges, blurred by two bilinear resamplings) 18.4–18.6.
    // Tolerances: smooth mean 0.25 and max 2; checkerboard mean 25.
    for c in [1, 2, 3] {
        for seed in 0..5 {
            let (e, worst) = round_trip_error(&smooth(84, 84, c), seed, 30.0);
            let (ec, _) = round_trip_error(&checker(84, 84, c), seed, 30.0);
            println!(
                "round trip, {c} channel(s), seed {seed}: mean abs error {e:.3} (max {worst}), checkerboard {ec:.2}"
            );
            assert!(e < 0.25, "{c} channels, seed {seed}: {e}");
            assert!(worst <= 2.0, "{c} channels, seed {seed}: {worst}");
            assert!(ec < 25.0, "{c} channels, seed {seed}: checkerboard {ec}");
        }
    }
}

#[test]
fn rotation_does_not_darken() {
    // A flat frame stays flat inside (bilinear weights sum to 1; no truncation bias).
    for c in [1, 3] {
        let l = layout(84, 84, c, (4, 4));
        let x = frame(84, 84, c, |_, _, _| 100);
        let mut op = ImageRotate::new(&l, 30.0, 5.0, 1.0, &mut rng(1)).unwrap();
        let y = run(&mut op, &x, &x, &mut rng(0)).unwrap();
        for yy in 20..64 {
            for xx in 20..64 {
                for ch in 0..c {
                    assert_eq!(data(&y)[(yy * 84 + xx) * c + ch], 100, "({yy}, {xx})");
                }
            }
        }
    }
}

#[test]
fn rotation_treats_channels_alike_and_fills_corners_with_zero() {
    let l3 = layout(84, 84, 3, (4, 4));
    let l1 = layout(84, 84, 1, (4, 4));
    let l2 = layout(84, 84, 2, (4, 4));
    let x3 = smooth(84, 84, 3);
    let mut r3 = ImageRotate::new(&l3, 30.0, 5.0, 1.0, &mut rng(4)).unwrap();
    let mut r1 = ImageRotate::new(&l1, 30.0, 5.0, 1.0, &mut rng(4)).unwrap();
    let mut r2 = ImageRotate::new(&l2, 30.0, 5.0, 1.0, &mut rng(4)).unwrap();
    let y3 = run(&mut r3, &x3, &x3, &mut rng(0)).unwrap();
    let x2 = Obs::Image(Image {
        height: 84,
        width: 84,
        channels: 2,
        data: data(&x3).chunks(3).flat_map(|p| [p[0], p[2]]).collect(),
    });
    let y2 = run(&mut r2, &x2, &x2, &mut rng(0)).unwrap();
    for ch in 0..3 {
        let plane: Vec<u8> = data(&x3).iter().skip(ch).step_by(3).copied().collect();
        let x1 = Obs::Image(Image {
            height: 84,
            width: 84,
            channels: 1,
            data: plane,
        });
        let y1 = run(&mut r1, &x1, &x1, &mut rng(0)).unwrap();
        let got3: Vec<u8> = data(&y3).iter().skip(ch).step_by(3).copied().collect();
        assert_eq!(got3, data(&y1), "channel {ch} (RGB)");
        if ch != 1 {
            let k = if ch == 0 { 0 } else { 1 };
            let got2: Vec<u8> = data(&y2).iter().skip(k).step_by(2).copied().collect();
            assert_eq!(got2, data(&y1), "channel {ch} (2-channel frame)");
        }
    }
    // The corners are uncovered after a 25–35° rotation.
    assert_eq!(&data(&y3)[0..3], &[0, 0, 0]);
    let last = 84 * 84 * 3;
    assert_eq!(&data(&y3)[last - 3..last], &[0, 0, 0]);
}

// ---------------------------------------------------------------------------------------------
// PixelLinearMap

#[test]
fn linear_map_without_noise_is_inverted() {
    for mode in [MapMode::PerPixel, MapMode::PerPatch] {
        for c in [1, 3] {
            let l = layout(84, 84, c, (4, 4));
            let x = smooth(84, 84, c);
            let mut op =
                PixelLinearMap::new(&l, mode, (0.8, 1.2), (-20.0, 20.0), 0.0, &mut rng(3)).unwrap();
            let y = run(&mut op, &x, &x, &mut rng(0)).unwrap();
            // Deterministic: the step generator is not used.
            assert_eq!(run(&mut op, &x, &x, &mut rng(1)).unwrap(), y);
            let inv = op.invert_noiseless(data(&y));
            assert_eq!(inv.len(), 84 * 84 * c);
            let (mut checked, mut worst) = (0, 0.0f64);
            for (i, (&xi, &yi)) in data(&x).iter().zip(data(&y)).enumerate() {
                assert!(inv[i].is_finite());
                if yi > 0 && yi < 255 {
                    let e = (inv[i] - f64::from(xi)).abs();
                    worst = worst.max(e);
                    assert!(e <= 1.0, "{mode:?}: value {i}: {} vs {xi}", inv[i]);
                    checked += 1;
                }
            }
            assert!(checked > 84 * 84 * c * 9 / 10, "{checked}");
            assert!(worst > 0.0);
            println!("{mode:?}, {c} channel(s): worst inversion error {worst:.3}");
        }
    }
}

#[test]
fn per_patch_gains_are_shared_within_a_patch() {
    let l = layout(84, 84, 3, (4, 4));
    let op = PixelLinearMap::new(
        &l,
        MapMode::PerPatch,
        (0.5, 2.0),
        (-10.0, 10.0),
        0.0,
        &mut rng(9),
    )
    .unwrap();
    let (g, b) = op.gains_biases();
    let li = img(&l);
    let mut per_patch = vec![None; 16];
    for yy in 0..84 {
        for xx in 0..84 {
            let p = patch_of(li, yy, xx);
            for ch in 0..3 {
                let i = (yy * 84 + xx) * 3 + ch;
                let v = *per_patch[p].get_or_insert((g[i], b[i]));
                assert_eq!(v, (g[i], b[i]));
            }
        }
    }
    let distinct: std::collections::BTreeSet<u64> =
        per_patch.iter().map(|v| v.unwrap().0.to_bits()).collect();
    assert_eq!(distinct.len(), 16);
}

#[test]
fn linear_map_noise_varies_per_step() {
    let l = layout(84, 84, 1, (4, 4));
    let x = smooth(84, 84, 1);
    let mut op = PixelLinearMap::new(
        &l,
        MapMode::PerPixel,
        (0.8, 1.2),
        (-5.0, 5.0),
        3.0,
        &mut rng(3),
    )
    .unwrap();
    let mut step = rng(10);
    let a = run(&mut op, &x, &x, &mut step).unwrap();
    let b = run(&mut op, &x, &x, &mut step).unwrap();
    assert_ne!(a, b);
    // Same generator state, same noise.
    assert_eq!(run(&mut op, &x, &x, &mut rng(10)).unwrap(), a);
    // The noise is about N(0, 3²): the two steps differ by about 3·√2 on average.
    let d: f64 = data(&a)
        .iter()
        .zip(data(&b))
        .map(|(p, q)| (f64::from(*p) - f64::from(*q)).abs())
        .sum::<f64>()
        / (84.0 * 84.0);
    assert!((2.5..4.5).contains(&d), "{d}");
    assert!(op.invert_noiseless(data(&a)).iter().all(|v| v.is_finite()));
}

proptest! {
    /// Same seeds, same parameters and the same noisy frames; outputs never NaN-derived garbage.
    #[test]
    fn linear_map_deterministic(seed in any::<u64>(), noise in 0.0f64..20.0, lo in 0.1f64..2.0, span in 0.0f64..2.0) {
        let l = layout(21, 17, 1, (3, 3));
        let x = checker(21, 17, 1);
        let mut a = PixelLinearMap::new(&l, MapMode::PerPatch, (lo, lo + span), (-50.0, 50.0), noise, &mut rng(seed)).unwrap();
        let mut b = PixelLinearMap::new(&l, MapMode::PerPatch, (lo, lo + span), (-50.0, 50.0), noise, &mut rng(seed)).unwrap();
        prop_assert_eq!(a.gains_biases(), b.gains_biases());
        prop_assert_eq!(a.describe(), b.describe());
        let ya = run(&mut a, &x, &x, &mut rng(seed ^ 3)).unwrap();
        let yb = run(&mut b, &x, &x, &mut rng(seed ^ 3)).unwrap();
        prop_assert_eq!(&ya, &yb);
        prop_assert!(a.invert_noiseless(data(&ya)).iter().all(|v| v.is_finite()));
    }
}

#[test]
fn linear_map_parameters_differ_across_seeds() {
    let l = layout(84, 84, 1, (4, 4));
    let a = PixelLinearMap::new(
        &l,
        MapMode::PerPixel,
        (0.8, 1.2),
        (-5.0, 5.0),
        0.0,
        &mut rng(1),
    )
    .unwrap();
    let b = PixelLinearMap::new(
        &l,
        MapMode::PerPixel,
        (0.8, 1.2),
        (-5.0, 5.0),
        0.0,
        &mut rng(2),
    )
    .unwrap();
    assert_ne!(a.gains_biases(), b.gains_biases());
    let (g, bias) = a.gains_biases();
    assert!(g.iter().all(|g| (0.8..=1.2).contains(g)));
    assert!(bias.iter().all(|b| (-5.0..=5.0).contains(b)));
}

// ---------------------------------------------------------------------------------------------
// Bad input and the full Atari chain

fn all_ops(l: &Layout) -> Vec<Box<dyn Evolution>> {
    let r = &mut rng(0);
    let masked = PatchMask::new(l, PatchSelect::Indices(vec![1]), r).unwrap();
    vec![
        Box::new(PatchReveal::new(masked.output(), PatchSelect::Count(1), r).unwrap()),
        Box::new(masked),
        Box::new(Distractors::new(l, 2, 4, 1.5, r).unwrap()),
        Box::new(ImageRotate::new(l, 30.0, 5.0, 1.0, r).unwrap()),
        Box::new(
            PixelLinearMap::new(l, MapMode::PerPixel, (0.8, 1.2), (-5.0, 5.0), 2.0, r).unwrap(),
        ),
    ]
}

#[test]
fn wrong_input_gives_typed_errors() {
    let l = layout(84, 84, 1, (4, 4));
    let good = checker(84, 84, 1);
    for mut op in all_ops(&l) {
        let k = op.kind();
        let cases = [
            checker(80, 84, 1),
            checker(84, 84, 3),
            Obs::Image(Image {
                height: 84,
                width: 84,
                channels: 1,
                data: vec![0; 100],
            }),
            Obs::Image(Image {
                height: 84,
                width: 84,
                channels: 1,
                data: vec![],
            }),
        ];
        for x in &cases {
            let e = run(op.as_mut(), x, &good, &mut rng(0)).unwrap_err();
            assert!(matches!(e, EvoError::InputDim { .. }), "{k}: {e}");
        }
        let e = run(
            op.as_mut(),
            &Obs::Vector(vec![0.0; 84 * 84]),
            &good,
            &mut rng(0),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                EvoError::ObsKind {
                    expected: "image",
                    got: "vector",
                    ..
                }
            ),
            "{k}: {e}"
        );
        assert!(run(op.as_mut(), &good, &good, &mut rng(0)).is_ok(), "{k}");
        let d = op.describe();
        assert!(!d.is_empty() && !d.contains('\n'), "{k}: {d}");
    }
}

#[test]
fn bad_parameters_give_errors() {
    let r = &mut rng(0);
    let l = layout(84, 84, 1, (4, 4));
    let vector = Layout::Vector(vec![Segment {
        name: "obs".into(),
        dim: 11,
        origin: "observation".into(),
    }]);
    let invalid = |e: Option<EvoError>| matches!(e, Some(EvoError::Invalid { .. }));
    let kind = |e: Option<EvoError>| matches!(e, Some(EvoError::ObsKind { .. }));

    // Layouts the pixel operators cannot work on.
    let mut bad_hidden = ImageLayout::new(84, 84, 1, (4, 4));
    bad_hidden.hidden.pop();
    let bad_layouts = [
        layout(84, 84, 1, (0, 4)),
        layout(84, 84, 1, (4, 0)),
        layout(8, 8, 1, (9, 2)),
        layout(0, 84, 1, (1, 1)),
        layout(84, 84, 0, (1, 1)),
        Layout::Image(bad_hidden),
    ];
    for bl in &bad_layouts {
        assert!(
            invalid(PatchMask::new(bl, PatchSelect::Count(1), r).err()),
            "{bl:?}"
        );
        assert!(invalid(
            PatchReveal::new(bl, PatchSelect::Count(1), r).err()
        ));
        assert!(invalid(Distractors::new(bl, 1, 1, 1.0, r).err()));
        assert!(invalid(ImageRotate::new(bl, 30.0, 5.0, 1.0, r).err()));
        assert!(invalid(
            PixelLinearMap::new(bl, MapMode::PerPixel, (1.0, 1.0), (0.0, 0.0), 0.0, r).err()
        ));
    }
    assert!(kind(
        PatchMask::new(&vector, PatchSelect::Count(1), r).err()
    ));
    assert!(kind(
        PatchReveal::new(&vector, PatchSelect::Count(1), r).err()
    ));
    assert!(kind(Distractors::new(&vector, 1, 1, 1.0, r).err()));
    assert!(kind(ImageRotate::new(&vector, 30.0, 5.0, 1.0, r).err()));
    assert!(kind(
        PixelLinearMap::new(&vector, MapMode::PerPixel, (1.0, 1.0), (0.0, 0.0), 0.0, r).err()
    ));

    // Patches.
    assert!(invalid(
        PatchMask::new(&l, PatchSelect::Indices(vec![16]), r).err()
    ));
    assert!(invalid(
        PatchMask::new(&l, PatchSelect::Indices(vec![usize::MAX]), r).err()
    ));
    assert!(invalid(
        PatchMask::new(&l, PatchSelect::Indices(vec![]), r).err()
    ));
    assert!(invalid(PatchMask::new(&l, PatchSelect::Count(0), r).err()));
    assert!(invalid(PatchMask::new(&l, PatchSelect::Count(17), r).err()));
    assert!(PatchMask::new(&l, PatchSelect::Count(16), r).is_ok());

    // Distractors.
    assert!(invalid(Distractors::new(&l, 0, 4, 1.0, r).err()));
    assert!(invalid(Distractors::new(&l, 1, 0, 1.0, r).err()));
    assert!(invalid(Distractors::new(&l, 1, 85, 1.0, r).err()));
    assert!(invalid(Distractors::new(&l, 1, 4, -1.0, r).err()));
    assert!(invalid(Distractors::new(&l, 1, 4, f64::NAN, r).err()));
    assert!(invalid(Distractors::new(&l, 1, 4, f64::INFINITY, r).err()));
    assert!(Distractors::new(&l, 1, 84, 1.0, r).is_ok());

    // Rotation.
    assert!(invalid(ImageRotate::new(&l, f64::NAN, 5.0, 1.0, r).err()));
    assert!(invalid(
        ImageRotate::new(&l, f64::INFINITY, 5.0, 1.0, r).err()
    ));
    assert!(invalid(ImageRotate::new(&l, 30.0, -1.0, 1.0, r).err()));
    assert!(invalid(ImageRotate::new(&l, 30.0, f64::NAN, 1.0, r).err()));
    assert!(invalid(ImageRotate::new(&l, 30.0, 5.0, f64::NAN, r).err()));

    // Linear map.
    let lm = |g: (f64, f64), b: (f64, f64), s: f64| {
        PixelLinearMap::new(&l, MapMode::PerPixel, g, b, s, &mut rng(0)).err()
    };
    assert!(invalid(lm((1.0, 1.0), (0.0, 0.0), -0.1)));
    assert!(invalid(lm((1.0, 1.0), (0.0, 0.0), f64::NAN)));
    assert!(invalid(lm((1.0, 1.0), (0.0, 0.0), f64::INFINITY)));
    assert!(invalid(lm((1.2, 0.8), (0.0, 0.0), 0.0)));
    assert!(invalid(lm((f64::NEG_INFINITY, 1.0), (0.0, 0.0), 0.0)));
    assert!(invalid(lm((0.5, f64::NAN), (0.0, 0.0), 0.0)));
    assert!(invalid(lm((1.0, 1.0), (5.0, -5.0), 0.0)));
    assert!(invalid(lm((1.0, 1.0), (0.0, f64::INFINITY), 0.0)));
    assert!(invalid(lm((-1.0, 1.0), (0.0, 0.0), 0.0)));
    assert!(invalid(lm((0.0, 1.0), (0.0, 0.0), 0.0)));
    assert!(lm((-1.2, -0.8), (255.0, 255.0), 0.0).is_none());
}

#[test]
fn the_atari_schedule_chains() {
    // remove patches → add moving objects → rotate (30±5)° → add patches → linear map with noise.
    for c in [1, 3] {
        let r = &mut rng(42);
        let l0 = layout(84, 84, c, (4, 4));
        let mask = PatchMask::new(&l0, PatchSelect::Count(4), r).unwrap();
        let dis = Distractors::new(mask.output(), 2, 6, 2.0, r).unwrap();
        let rot = ImageRotate::new(dis.output(), 30.0, 5.0, 1.0, r).unwrap();
        let rev = PatchReveal::new(rot.output(), PatchSelect::Count(2), r).unwrap();
        let lin = PixelLinearMap::new(
            rev.output(),
            MapMode::PerPatch,
            (0.8, 1.2),
            (-10.0, 10.0),
            2.0,
            r,
        )
        .unwrap();
        let mut chain: Vec<Box<dyn Evolution>> = vec![
            Box::new(mask),
            Box::new(dis),
            Box::new(rot),
            Box::new(rev),
            Box::new(lin),
        ];
        let kinds: Vec<&str> = chain.iter().map(|o| o.kind()).collect();
        assert_eq!(
            kinds,
            [
                "patch-mask",
                "distractors",
                "image-rotate",
                "patch-reveal",
                "pixel-linear-map"
            ]
        );
        for w in chain.windows(2) {
            assert_eq!(w[0].output(), w[1].input());
        }
        let out = img(chain[4].output());
        assert_eq!(out.history.len(), 5);
        assert_eq!(out.hidden.iter().filter(|h| **h).count(), 2);
        let raw = checker(84, 84, c);
        let mut step = rng(7);
        for op in chain.iter_mut() {
            op.reset(&mut step);
        }
        for _ in 0..5 {
            let mut s = raw.clone();
            for op in chain.iter_mut() {
                s = run(op.as_mut(), &s, &raw, &mut step).unwrap();
            }
            assert_eq!(data(&s).len(), 84 * 84 * c);
        }
    }
}
