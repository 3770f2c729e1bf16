//! Layouts: what an observation space S_n is made of, so that a later stage can refer to sensors by
//! name and a user can print what a stage observes.
use serde::{Deserialize, Serialize};
use serl_envs::{Env, Space};

/// A named run of values in a vector observation.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    /// A sensor-panel group name (`qvel/rootx`) or the name an operator gave (`linear_map`).
    pub name: String,
    pub dim: usize,
    /// How the values were formed, innermost first (e.g. `qvel/rootx ∘ rotate(+31.2°, with qvel/rootz)`).
    pub origin: String,
}

/// An image observation divided into a grid of patches — the pixel "sensors".
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageLayout {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    /// Patch grid (rows, cols) used by the patch operators.
    pub grid: (usize, usize),
    /// Per patch (row-major), whether it is currently hidden.
    pub hidden: Vec<bool>,
    /// What has been done to the frame so far, in order.
    pub history: Vec<String>,
}

impl ImageLayout {
    pub fn new(height: usize, width: usize, channels: usize, grid: (usize, usize)) -> Self {
        Self {
            height,
            width,
            channels,
            grid,
            hidden: vec![false; grid.0 * grid.1],
            history: Vec::new(),
        }
    }
    pub fn len(&self) -> usize {
        self.height * self.width * self.channels
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Pixel rectangle `(y0, y1, x0, x1)` (half-open) of patch `p` (row-major index).
    pub fn patch_rect(&self, p: usize) -> (usize, usize, usize, usize) {
        let (r, c) = (p / self.grid.1, p % self.grid.1);
        let (ph, pw) = (
            self.height.div_ceil(self.grid.0),
            self.width.div_ceil(self.grid.1),
        );
        (
            r * ph,
            ((r + 1) * ph).min(self.height),
            c * pw,
            ((c + 1) * pw).min(self.width),
        )
    }
}

/// The layout of one observation space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Layout {
    Vector(Vec<Segment>),
    Image(ImageLayout),
}

impl Layout {
    /// The default observation of an env with a sensor panel, one segment per panel group.
    pub fn of_env(env: &dyn Env) -> Layout {
        let mut groups: Vec<(usize, usize)> = env
            .sensor_panel()
            .iter()
            .enumerate()
            .filter_map(|(i, g)| g.obs_offset.map(|o| (o, i)))
            .collect();
        groups.sort();
        if groups.is_empty() {
            return match env.observation_space() {
                Space::Box(b) if b.shape.len() == 3 => {
                    Layout::Image(ImageLayout::new(b.shape[0], b.shape[1], b.shape[2], (4, 4)))
                }
                s => Layout::Vector(vec![Segment {
                    name: "obs".into(),
                    dim: s.flat_dim(),
                    origin: "observation".into(),
                }]),
            };
        }
        Layout::Vector(
            groups
                .into_iter()
                .map(|(_, i)| {
                    let g = &env.sensor_panel()[i];
                    Segment {
                        name: g.name.clone(),
                        dim: g.dim,
                        origin: g.source.clone(),
                    }
                })
                .collect(),
        )
    }
    /// Number of scalars.
    pub fn dim(&self) -> usize {
        match self {
            Layout::Vector(s) => s.iter().map(|s| s.dim).sum(),
            Layout::Image(i) => i.len(),
        }
    }
    pub fn segments(&self) -> &[Segment] {
        match self {
            Layout::Vector(s) => s,
            Layout::Image(_) => &[],
        }
    }
    /// Offset of each segment.
    pub fn offsets(&self) -> Vec<usize> {
        let mut off = 0;
        self.segments()
            .iter()
            .map(|s| {
                let o = off;
                off += s.dim;
                o
            })
            .collect()
    }
    /// Index of the segment called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.segments().iter().position(|s| s.name == name)
    }
    /// The space of observations with this layout.
    pub fn space(&self) -> Space {
        match self {
            Layout::Vector(_) => Space::Box(serl_envs::BoxSpace::unbounded(self.dim())),
            Layout::Image(i) => Space::Box(serl_envs::BoxSpace::uniform(
                0.0,
                255.0,
                vec![i.height, i.width, i.channels],
                serl_envs::DType::U8,
            )),
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Layout::Vector(segs) => {
                writeln!(
                    f,
                    "vector of {} values in {} segments:",
                    self.dim(),
                    segs.len()
                )?;
                let mut off = 0;
                for s in segs {
                    writeln!(
                        f,
                        "  [{off:>3}..{:>3}) {:<24} {}",
                        off + s.dim,
                        s.name,
                        s.origin
                    )?;
                    off += s.dim;
                }
                Ok(())
            }
            Layout::Image(i) => {
                let hidden = i.hidden.iter().filter(|h| **h).count();
                writeln!(
                    f,
                    "image {}x{}x{}, {}x{} patches ({hidden} hidden)",
                    i.height, i.width, i.channels, i.grid.0, i.grid.1
                )?;
                for h in &i.history {
                    writeln!(f, "  {h}")?;
                }
                Ok(())
            }
        }
    }
}
