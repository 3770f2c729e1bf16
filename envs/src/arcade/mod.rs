//! Native Rust arcade games with Atari-like frames (210 × 160 RGB, the ALE's screen), one file per
//! game. Each steps one Atari frame per `step` — as ALE's `NoFrameskip` ids do — so that frame
//! skipping, max-pooling, grey-scale, resizing and stacking stay wrappers
//! ([`crate::wrappers`]), as in Gymnasium's `AtariPreprocessing`. Their rules and how they differ from
//! the Atari originals are in docs/games/.
//!
//! - [`pong`]: `PongNative-v0` (alias `pong`);
//! - [`bank_heist`]: `BankHeistNative-v0` (alias `bankheist`);
//! - [`freeway`]: `FreewayNative-v0` (alias `freeway`);
//! - [`road_runner`]: `RoadRunnerNative-v0` (alias `roadrunner`).
pub mod bank_heist;
pub mod freeway;
pub mod pong;
pub mod road_runner;

pub use bank_heist::BankHeist;
pub use freeway::Freeway;
pub use pong::Pong;
pub use road_runner::RoadRunner;

/// The ALE screen: rows, columns, channels.
pub const HEIGHT: usize = 210;
pub const WIDTH: usize = 160;

/// An RGB frame being drawn.
#[derive(Clone, Debug)]
pub struct Canvas {
    pub data: Vec<u8>,
}

impl Default for Canvas {
    fn default() -> Self {
        Self {
            data: vec![0; HEIGHT * WIDTH * 3],
        }
    }
}

impl Canvas {
    /// Fills the whole frame with `rgb`.
    pub fn clear(&mut self, rgb: [u8; 3]) {
        for px in self.data.chunks_exact_mut(3) {
            px.copy_from_slice(&rgb);
        }
    }
    /// Fills rows `y..y+h`, columns `x..x+w` (clipped to the screen) with `rgb`.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, rgb: [u8; 3]) {
        let (x0, x1) = (x.max(0), (x + w).min(WIDTH as i64));
        let (y0, y1) = (y.max(0), (y + h).min(HEIGHT as i64));
        for row in y0..y1 {
            for col in x0..x1 {
                let i = (row as usize * WIDTH + col as usize) * 3;
                self.data[i..i + 3].copy_from_slice(&rgb);
            }
        }
    }
    /// Draws `value` in a blocky 3 × 5 font scaled by `scale`, its left edge at `x`.
    pub fn number(&mut self, value: u32, x: i64, y: i64, scale: i64, rgb: [u8; 3]) {
        let digits: Vec<u32> = value
            .to_string()
            .bytes()
            .map(|b| (b - b'0') as u32)
            .collect();
        for (k, d) in digits.iter().enumerate() {
            let left = x + k as i64 * 4 * scale;
            for (row, bits) in FONT[*d as usize].iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) != 0 {
                        let (px, py) = (left + col * scale, y + row as i64 * scale);
                        self.rect(px, py, scale, scale, rgb);
                    }
                }
            }
        }
    }
    /// The frame as an observation image.
    pub fn image(&self) -> crate::Image {
        crate::Image {
            height: HEIGHT,
            width: WIDTH,
            channels: 3,
            data: self.data.clone(),
        }
    }
}

/// Digits 0–9, five rows of three bits each (left bit first).
const FONT: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b001, 0b001, 0b001],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// The observation space of every game: 210 × 160 × 3 bytes.
pub fn frame_space() -> crate::Space {
    crate::Space::Box(crate::BoxSpace::uniform(
        0.0,
        255.0,
        vec![HEIGHT, WIDTH, 3],
        crate::DType::U8,
    ))
}
