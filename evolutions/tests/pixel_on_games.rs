//! The `paper` pixel schedule on the four arcade games' real frames (issue 15): at every stage the
//! frame keeps its size; stage 1 blacks out exactly its hidden patches and leaves every other pixel
//! as the game drew it; stage 2's distractors move and never cover the whole frame; stage 4 shows
//! its revealed patches with the raw frame's content again; a seed repeats every stage's frames.
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Env, Image, make};
use serl_evolutions::{Layout, Schedule, StagedEnv};

const GAMES: [&str; 4] = ["pong", "freeway", "bankheist", "roadrunner"];

/// Plays `frames` steps of seeded random actions at the last stage; returns s_0..s_5 per step.
fn frames(game: &str, seed: u64, frames: usize) -> (Vec<Vec<Image>>, Layout, Layout) {
    let env = make(game).unwrap();
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), seed)
        .unwrap();
    let (l1, l4) = (chain.layouts[1].clone(), chain.layouts[4].clone());
    let mut staged = StagedEnv::new(env, chain, 5, seed).unwrap();
    let mut rng = StdRng::seed_from_u64(seed);
    staged.reset(Some(seed)).unwrap();
    let mut out = Vec::new();
    for _ in 0..frames {
        let a = staged.action_space().sample_action(&mut rng);
        let s = staged.step(&a).unwrap();
        let all = (0..=5)
            .map(|k| staged.stage_obs(k).unwrap().as_image().unwrap().clone())
            .collect();
        out.push(all);
        if s.terminated || s.truncated {
            staged.reset(None).unwrap();
        }
    }
    (out, l1, l4)
}

fn hidden(l: &Layout) -> Vec<(usize, usize, usize, usize)> {
    let Layout::Image(i) = l else {
        panic!("image layout")
    };
    (0..i.hidden.len())
        .filter(|&p| i.hidden[p])
        .map(|p| i.patch_rect(p))
        .collect()
}

fn inside(rects: &[(usize, usize, usize, usize)], y: usize, x: usize) -> bool {
    rects
        .iter()
        .any(|&(y0, y1, x0, x1)| (y0..y1).contains(&y) && (x0..x1).contains(&x))
}

#[test]
fn the_paper_pixel_schedule_on_every_game() {
    for game in GAMES {
        let (run, l1, l4) = frames(game, 3, 40);
        let (mask1, mask4) = (hidden(&l1), hidden(&l4));
        assert!(!mask1.is_empty() && mask4.len() < mask1.len(), "{game}");
        for (t, s) in run.iter().enumerate() {
            for img in s {
                assert_eq!(
                    (img.height, img.width, img.channels),
                    (210, 160, 3),
                    "{game}"
                );
            }
            let (raw, s1, s2, s4) = (&s[0], &s[1], &s[2], &s[4]);
            for y in 0..210 {
                for x in 0..160 {
                    let i = (y * 160 + x) * 3;
                    let (r, m) = (&raw.data[i..i + 3], &s1.data[i..i + 3]);
                    if inside(&mask1, y, x) {
                        assert_eq!(m, [0, 0, 0], "{game} t{t}: stage 1 hides ({y},{x})");
                    } else {
                        assert_eq!(m, r, "{game} t{t}: stage 1 keeps ({y},{x})");
                    }
                }
            }
            assert_ne!(s2, s1, "{game} t{t}: stage 2 draws distractors");
            let covered = s2
                .data
                .chunks(3)
                .zip(s1.data.chunks(3))
                .filter(|(a, b)| a != b)
                .count();
            assert!(
                covered < 210 * 160 / 4,
                "{game}: distractors cover {covered} pixels"
            );
            // Stage 4 shows the revealed patches with the raw frame's content.
            for &&(y0, y1, x0, x1) in &mask1
                .iter()
                .filter(|r| !mask4.contains(r))
                .collect::<Vec<_>>()
            {
                for y in y0..y1 {
                    let (a, b) = ((y * 160 + x0) * 3, (y * 160 + x1) * 3);
                    assert_eq!(
                        s4.data[a..b],
                        raw.data[a..b],
                        "{game} t{t}: row {y} revealed"
                    );
                }
            }
        }
        // Distractors move from frame to frame.
        let diff =
            |a: &Image, b: &Image| a.data.iter().zip(&b.data).filter(|(x, y)| x != y).count();
        assert!(diff(&run[0][2], &run[10][2]) > 0, "{game}");
        let (again, _, _) = frames(game, 3, 40);
        assert_eq!(run, again, "{game}: a seed repeats every stage's frames");
    }
}
