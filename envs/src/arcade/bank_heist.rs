//! `BankHeistNative-v0`: Atari 2600 Bank Heist's mechanics in Rust, one Atari frame per step
//! (docs/games/bankheist.md).
//!
//! The getaway car drives through a city of streets on a grid of 8-px cells. Three banks stand
//! at street cells. Robbing one (driving into it) pays 10, 20, 30, … (the n-th robbery in a city
//! pays 10·n), and 90 frames later a police car sets off from it and chases the car along the
//! streets, a little slower. A new bank opens elsewhere. FIRE drops dynamite, which explodes 40 frames later:
//! police within one cell of it are destroyed (+50 each), and so is the car if it is that close.
//! Fuel runs down while the car drives. Leaving the city through the right edge moves to a new
//! city (another street plan, full fuel, fresh banks). Being caught or running out of fuel costs
//! one of four lives; the game ends when they are gone. Actions are the ALE's 18; the city plans
//! and bank sites come from the reset's seed.
use super::{Canvas, Game};
use crate::core::Info;
use crate::error::Result;
use crate::kwargs::KwReader;
use rand::Rng;
use rand::rngs::StdRng;
use std::collections::VecDeque;

const WALL: [u8; 3] = [110, 156, 66];
const STREET: [u8; 3] = [142, 142, 142];
const CAR: [u8; 3] = [252, 252, 84];
const BANK: [u8; 3] = [236, 236, 236];
const POLICE: [u8; 3] = [24, 26, 167];
const DYNAMITE: [u8; 3] = [200, 72, 72];
const FUEL: [u8; 3] = [228, 111, 111];
const TEXT: [u8; 3] = [252, 252, 84];
/// The city: `COLS` × `ROWS` cells of `CELL` px, its top-left corner at (0, TOP).
const CELL: i64 = 8;
const COLS: usize = 20;
const ROWS: usize = 17;
const TOP: i64 = 40;
/// Frames per cell: the car's speed, and the police's (slower).
const CAR_FRAMES: u32 = 8;
const POLICE_FRAMES: u32 = 10;
const FUSE: u32 = 40;
/// Frames before a robbed bank's police car sets off from it.
const POLICE_DELAY: u32 = 90;
/// Fuel lasts this many frames of driving.
const FUEL_FRAMES: f64 = 3000.0;
const LIVES: u32 = 4;
const RESPAWN: u32 = 60;
/// The row of the city's entrance (left edge) and exit (right edge).
const EXIT_ROW: usize = 8;

/// The ALE's 18 actions as (dx, dy, fire).
const MOVES: [(i64, i64, bool); 18] = [
    (0, 0, false),
    (0, 0, true),
    (0, -1, false),
    (1, 0, false),
    (-1, 0, false),
    (0, 1, false),
    (1, -1, false),
    (-1, -1, false),
    (1, 1, false),
    (-1, 1, false),
    (0, -1, true),
    (1, 0, true),
    (-1, 0, true),
    (0, 1, true),
    (1, -1, true),
    (-1, -1, true),
    (1, 1, true),
    (-1, 1, true),
];

type Cell = (usize, usize);

pub struct BankHeist {
    open: [[bool; COLS]; ROWS],
    car: Cell,
    heading: (i64, i64),
    banks: Vec<Cell>,
    police: Vec<Cell>,
    /// Robbed banks turning into police cars: (cell, frames left).
    pending: Vec<(Cell, u32)>,
    dynamite: Option<(Cell, u32)>,
    robbed_here: u32,
    fuel: f64,
    lives: u32,
    score: u32,
    frame: u32,
    respawn_in: u32,
    /// The current city's walls and streets (drawn once per city).
    streets: Canvas,
}

impl BankHeist {
    fn new() -> Self {
        Self {
            open: [[false; COLS]; ROWS],
            car: (0, EXIT_ROW),
            heading: (0, 0),
            banks: Vec::new(),
            police: Vec::new(),
            pending: Vec::new(),
            dynamite: None,
            robbed_here: 0,
            fuel: 1.0,
            lives: LIVES,
            score: 0,
            frame: 0,
            respawn_in: 0,
            streets: Canvas::default(),
        }
    }

    /// Points so far and lives left.
    pub fn score(&self) -> (u32, u32) {
        (self.score, self.lives)
    }

    /// A new city: horizontal streets on every 4th row (whole width, so every street connects),
    /// vertical streets on every 4th column with about a third of their blocks closed; fresh
    /// banks, no police, full fuel, the car at the entrance.
    fn new_city(&mut self, rng: &mut StdRng) {
        self.open = [[false; COLS]; ROWS];
        for r in (0..ROWS).step_by(4) {
            self.open[r] = [true; COLS];
        }
        for c in (0..COLS).step_by(4) {
            for block in 0..ROWS / 4 {
                if rng.random_bool(0.67) {
                    for r in block * 4..=block * 4 + 4 {
                        self.open[r][c] = true;
                    }
                }
            }
        }
        self.streets.clear(WALL);
        for (r, row) in self.open.iter().enumerate() {
            for (col, open) in row.iter().enumerate() {
                if *open {
                    let y = TOP + r as i64 * CELL;
                    self.streets.rect(col as i64 * CELL, y, CELL, CELL, STREET);
                }
            }
        }
        self.police.clear();
        self.pending.clear();
        self.banks.clear();
        self.dynamite = None;
        (self.robbed_here, self.fuel) = (0, 1.0);
        self.car = (0, EXIT_ROW);
        self.heading = (0, 0);
        for _ in 0..3 {
            self.open_bank(rng);
        }
    }

    fn open_bank(&mut self, rng: &mut StdRng) {
        loop {
            let cell = (rng.random_range(2..COLS), rng.random_range(0..ROWS));
            let (c, r) = cell;
            if self.open[r][c] && cell != self.car && !self.banks.contains(&cell) {
                self.banks.push(cell);
                return;
            }
        }
    }

    fn is_open(&self, c: i64, r: i64) -> bool {
        (0..COLS as i64).contains(&c)
            && (0..ROWS as i64).contains(&r)
            && self.open[r as usize][c as usize]
    }

    /// One cell of driving: the commanded direction if its street is open (a horizontal one
    /// first on diagonals), else straight on if open. Returns whether the car left the city.
    fn drive(&mut self, dx: i64, dy: i64) -> bool {
        let (c, r) = (self.car.0 as i64, self.car.1 as i64);
        if c == COLS as i64 - 1 && r == EXIT_ROW as i64 && dx > 0 {
            return true;
        }
        let tries = [(dx, 0), (0, dy), self.heading];
        if let Some(&(hx, hy)) = tries
            .iter()
            .find(|(x, y)| (*x != 0 || *y != 0) && self.is_open(c + x, r + y))
        {
            self.heading = (hx, hy);
            self.car = ((c + hx) as usize, (r + hy) as usize);
            self.fuel -= CAR_FRAMES as f64 / FUEL_FRAMES;
        }
        false
    }

    /// The first step of a shortest street path from `from` to the car.
    fn towards_car(&self, from: Cell) -> Cell {
        self.step_towards(self.car, from)
    }

    /// The first step of a shortest street path from `from` to `to` (breadth-first search).
    fn step_towards(&self, to: Cell, from: Cell) -> Cell {
        let mut prev = [[None; COLS]; ROWS];
        let mut queue = VecDeque::from([to]);
        prev[to.1][to.0] = Some(to);
        while let Some((c, r)) = queue.pop_front() {
            if (c, r) == from {
                return prev[r][c].expect("visited");
            }
            for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (nc, nr) = (c as i64 + dx, r as i64 + dy);
                if self.is_open(nc, nr) && prev[nr as usize][nc as usize].is_none() {
                    prev[nr as usize][nc as usize] = Some((c, r));
                    queue.push_back((nc as usize, nr as usize));
                }
            }
        }
        from
    }

    /// Dynamite's explosion: police within one cell destroyed, and the car if it is that close.
    /// Returns (reward, car destroyed).
    fn explode(&mut self, at: Cell) -> (f64, bool) {
        let near = |p: &Cell| p.0.abs_diff(at.0) <= 1 && p.1.abs_diff(at.1) <= 1;
        let before = self.police.len();
        self.police.retain(|p| !near(p));
        (50.0 * (before - self.police.len()) as f64, near(&self.car))
    }

    /// One frame of play; returns (reward, life lost).
    fn play(&mut self, action: usize, rng: &mut StdRng) -> (f64, bool) {
        let (dx, dy, fire) = MOVES[action];
        let mut reward = 0.0;
        if fire && self.dynamite.is_none() {
            self.dynamite = Some((self.car, FUSE));
        }
        if self.frame.is_multiple_of(CAR_FRAMES) {
            if self.drive(dx, dy) {
                self.new_city(rng);
                return (0.0, false);
            }
            if let Some(i) = self.banks.iter().position(|b| *b == self.car) {
                self.banks.remove(i);
                self.robbed_here += 1;
                reward += 10.0 * self.robbed_here as f64;
                self.pending.push((self.car, POLICE_DELAY));
                self.open_bank(rng);
            }
        }
        for (cell, left) in &mut self.pending {
            *left -= 1;
            if *left == 0 {
                self.police.push(*cell);
            }
        }
        self.pending.retain(|(_, left)| *left > 0);
        if self.frame.is_multiple_of(POLICE_FRAMES) {
            let moved: Vec<Cell> = self.police.iter().map(|p| self.towards_car(*p)).collect();
            self.police = moved;
        }
        let mut lost = false;
        if let Some((at, fuse)) = self.dynamite {
            if fuse == 0 {
                let (r, hit) = self.explode(at);
                reward += r;
                lost |= hit;
                self.dynamite = None;
            } else {
                self.dynamite = Some((at, fuse - 1));
            }
        }
        lost |= self.police.contains(&self.car) || self.fuel <= 0.0;
        (reward, lost)
    }
}

impl Game for BankHeist {
    const ID: &'static str = "BankHeistNative-v0";
    const ACTIONS: usize = 18;

    fn from_kwargs(_kw: &mut KwReader) -> Result<Self> {
        Ok(BankHeist::new())
    }
    fn restart(&mut self, rng: &mut StdRng) {
        (self.lives, self.score, self.frame, self.respawn_in) = (LIVES, 0, 0, 0);
        self.new_city(rng);
    }
    fn frame(&mut self, a: usize, rng: &mut StdRng) -> (f64, bool) {
        let mut reward = 0.0;
        if self.respawn_in > 0 {
            self.respawn_in -= 1;
        } else {
            let (r, lost) = self.play(a, rng);
            reward = r;
            self.score += r as u32;
            if lost {
                self.lives -= 1;
                self.respawn_in = RESPAWN;
                (self.car, self.heading, self.fuel) = ((0, EXIT_ROW), (0, 0), 1.0);
                self.police.clear();
                self.pending.clear();
                self.dynamite = None;
            }
        }
        self.frame += 1;
        (reward, self.lives == 0)
    }
    fn draw(&self, c: &mut Canvas) {
        c.copy_from(&self.streets);
        let at = |cell: Cell| (cell.0 as i64 * CELL + 1, TOP + cell.1 as i64 * CELL + 1);
        for b in &self.banks {
            let (x, y) = at(*b);
            c.rect(x, y, 6, 6, BANK);
        }
        for p in &self.police {
            let (x, y) = at(*p);
            c.rect(x, y, 6, 6, POLICE);
        }
        if let Some((d, _)) = self.dynamite {
            let (x, y) = at(d);
            c.rect(x + 2, y + 2, 2, 2, DYNAMITE);
        }
        if self.respawn_in == 0 || self.respawn_in % 8 < 4 {
            let (x, y) = at(self.car);
            c.rect(x, y, 6, 6, CAR);
        }
        c.number(self.score, 60, 10, 3, TEXT);
        c.rect(8, 190, (self.fuel.max(0.0) * 60.0) as i64, 4, FUEL);
        for k in 0..self.lives as i64 {
            c.rect(100 + 10 * k, 190, 6, 4, CAR);
        }
    }
    fn info(&self) -> Info {
        let mut info = Info::default();
        info.insert("lives", self.lives as f64);
        info.insert("score", self.score as f64);
        info.insert("fuel", self.fuel);
        info
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game(seed: u64, cap: usize, policy: &mut dyn FnMut(&BankHeist) -> usize) -> (f64, usize) {
        let (ret, frames, _) = super::super::play::<BankHeist>(seed, cap, policy);
        (ret, frames)
    }

    /// Standing still scores nothing and never ends (no fuel is used); driving to the nearest
    /// bank along the streets robs banks, and the police that follow end the game; a seed repeats.
    #[test]
    fn idle_scores_nothing_robbing_banks_scores() {
        assert_eq!(game(0, 5_000, &mut |_| 0), (0.0, 5_000));
        // Head for the nearest bank by the police's own path finder, run from the car to it.
        let mut robber = |e: &BankHeist| {
            let Some(&bank) = e
                .banks
                .iter()
                .min_by_key(|b| b.0.abs_diff(e.car.0) + b.1.abs_diff(e.car.1))
            else {
                return 0;
            };
            let next = e.step_towards(bank, e.car);
            match (
                next.0 as i64 - e.car.0 as i64,
                next.1 as i64 - e.car.1 as i64,
            ) {
                (1, _) => 3,
                (-1, _) => 4,
                (_, 1) => 5,
                (_, -1) => 2,
                _ => 0,
            }
        };
        let (r1, f1) = game(2, 20_000, &mut robber);
        assert_eq!(
            game(2, 20_000, &mut robber),
            (r1, f1),
            "same seed, same game"
        );
        assert!(r1 >= 60.0, "robbing banks scores: {r1} in {f1} frames");
    }
}
