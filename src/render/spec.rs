//! The raster specification: size, scale, ego placement and channel list.
//! It comes from the model's metadata, so the renderer draws exactly what the
//! model was trained on.

use crate::error::{Error, Result};

/// One birdview channel. Values are coverage in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// The union of lanes and junctions.
    DrivableArea,
    /// Painted lane boundaries and road edges (virtual ones are not drawn).
    LaneBoundaries,
    /// Boxes of every agent but the ego (model- and host-driven alike).
    OtherAgents,
    /// The front third of every agent's box, the ego's too: shows headings.
    AgentFronts,
    /// The ego's own box.
    Ego,
    /// The ego's current waypoint as a disc of the waypoint radius.
    Waypoint,
    /// Stop lines whose light is red.
    LightRed,
    /// Stop lines whose light is yellow.
    LightYellow,
    /// Stop lines whose light is green.
    LightGreen,
    /// Every lane's centre line, junction connectors included, one pixel
    /// wide: where cars drive, which the painted boundaries do not show
    /// inside junctions. Not in the standard raster; a model lists it to
    /// get it.
    LaneCentres,
    /// The area of every lane running against the ego: each lane's centre
    /// line stroked as wide as the lane, valued by how much its direction
    /// opposes the ego's heading (max(0, -cos of the angle between them):
    /// 1 for a lane coming head-on, 0 for one crossing or going the ego's
    /// way). The painted boundaries look the same between lanes of one
    /// direction and of two, so without it a model can tell its side of a
    /// two-way road only from the other cars. Not in the standard raster.
    /// Lanes are drawn in map order, so where lanes overlap (junctions)
    /// the last drawn shows.
    OncomingLanes,
    /// OncomingLanes of the net lane direction: where lanes overlap their
    /// directions add up (each component clamped to [-1, 1]) before the
    /// ego's heading is applied, so a turning car's own connector is never
    /// shown against it because an opposite one was drawn over it, and
    /// opposite lanes that overlap cancel. Not in the standard raster.
    OncomingLanesNet,
    /// Give-way lines (the map's [`crate::map::YieldLine`]s: where a lane
    /// enters a junction without the right of way and no light governs
    /// it), as thick as stop lines, valued by the share of the lane's
    /// links that yield. Nothing else in a birdview tells a priority road
    /// from a minor one. Maps without them (torchdrivesim's) draw an
    /// empty plane. Not in the standard raster.
    YieldLines,
}

impl Channel {
    /// The channels of the standard raster, in its order (the fixture model's and render-only
    /// scenes'; the shipped model lists oncoming_lanes after them).
    pub const STANDARD: [Channel; 9] = [
        Channel::DrivableArea,
        Channel::LaneBoundaries,
        Channel::OtherAgents,
        Channel::AgentFronts,
        Channel::Ego,
        Channel::Waypoint,
        Channel::LightRed,
        Channel::LightYellow,
        Channel::LightGreen,
    ];

    /// Every channel the renderer draws: the standard ones, then the others.
    pub const KNOWN: [Channel; 13] = {
        let mut all = [Channel::LaneCentres; 13];
        let mut i = 0;
        while i < Channel::STANDARD.len() {
            all[i] = Channel::STANDARD[i];
            i += 1;
        }
        all[i + 1] = Channel::OncomingLanes;
        all[i + 2] = Channel::OncomingLanesNet;
        all[i + 3] = Channel::YieldLines;
        all
    };

    /// The name used in model metadata and the Python pipeline.
    pub fn name(self) -> &'static str {
        match self {
            Channel::DrivableArea => "drivable_area",
            Channel::LaneBoundaries => "lane_boundaries",
            Channel::OtherAgents => "other_agents",
            Channel::AgentFronts => "agent_fronts",
            Channel::Ego => "ego",
            Channel::Waypoint => "waypoint",
            Channel::LightRed => "light_red",
            Channel::LightYellow => "light_yellow",
            Channel::LightGreen => "light_green",
            Channel::LaneCentres => "lane_centres",
            Channel::OncomingLanes => "oncoming_lanes",
            Channel::OncomingLanesNet => "oncoming_lanes_net",
            Channel::YieldLines => "yield_lines",
        }
    }

    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::KNOWN.iter().copied().find(|c| c.name() == name)
    }
}

/// Size, scale, ego placement and channels of a birdview.
#[derive(Debug, Clone, PartialEq)]
pub struct RasterSpec {
    pub width: u32,
    pub height: u32,
    pub meters_per_pixel: f64,
    pub ego_col: f64,
    pub ego_row: f64,
    pub channels: Vec<Channel>,
}

/// Largest raster side accepted: keeps a bad spec from allocating gigabytes.
pub const MAX_SIDE: u32 = 1024;

impl RasterSpec {
    /// The spec the shipped model and the fixture model use: 64 x 64 pixels
    /// of 0.6 m (38.4 m across), the ego 26.4 m from the top edge, all channels.
    pub fn standard() -> RasterSpec {
        RasterSpec {
            width: 64,
            height: 64,
            meters_per_pixel: 0.6,
            ego_col: 32.0,
            ego_row: 44.0,
            channels: Channel::STANDARD.to_vec(),
        }
    }

    /// Parses channel names and checks every field.
    pub fn new(width: u32, height: u32, meters_per_pixel: f64, ego_col: f64, ego_row: f64, channel_names: &[String]) -> Result<RasterSpec> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(Error::invalid(format!("raster size {width}x{height} is outside 1..={MAX_SIDE}")));
        }
        if !(meters_per_pixel.is_finite() && meters_per_pixel > 0.01 && meters_per_pixel < 100.0) {
            return Err(Error::invalid(format!("raster meters_per_pixel {meters_per_pixel} is outside (0.01, 100)")));
        }
        if !(ego_col.is_finite() && ego_row.is_finite() && (0.0..=width as f64).contains(&ego_col) && (0.0..=height as f64).contains(&ego_row)) {
            return Err(Error::invalid(format!("raster ego position ({ego_col}, {ego_row}) is outside the {width}x{height} image")));
        }
        if channel_names.is_empty() {
            return Err(Error::invalid("raster has no channels"));
        }
        let mut channels = Vec::with_capacity(channel_names.len());
        for n in channel_names {
            let c = Channel::from_name(n).ok_or_else(|| {
                let known: Vec<&str> = Channel::KNOWN.iter().map(|c| c.name()).collect();
                Error::invalid(format!("unknown raster channel '{n}' (the renderer draws: {})", known.join(", ")))
            })?;
            if channels.contains(&c) {
                return Err(Error::invalid(format!("raster channel '{n}' is listed twice")));
            }
            channels.push(c);
        }
        Ok(RasterSpec { width, height, meters_per_pixel, ego_col, ego_row, channels })
    }

    /// Floats in one birdview (channels x height x width).
    pub fn len(&self) -> usize {
        self.channels.len() * self.plane_len()
    }

    pub fn plane_len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn channel_names(&self) -> Vec<String> {
        self.channels.iter().map(|c| c.name().to_string()).collect()
    }

    /// Metres from the ego to the nearest edge of the image: anything
    /// centred closer than this is in the image.
    pub fn sure_radius(&self) -> f64 {
        let w = self.width as f64;
        let h = self.height as f64;
        self.ego_col.min(w - self.ego_col).min(self.ego_row).min(h - self.ego_row).max(0.0) * self.meters_per_pixel
    }

    /// Half the diagonal of the view in metres, measured from the ego: the
    /// radius within which anything can appear in the image.
    pub fn view_radius(&self) -> f64 {
        let w = self.width as f64;
        let h = self.height as f64;
        let dx = self.ego_col.max(w - self.ego_col);
        let dy = self.ego_row.max(h - self.ego_row);
        dx.hypot(dy) * self.meters_per_pixel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_is_known_and_the_standard_ones_come_first() {
        // An exhaustive match: a new variant does not compile until it is placed here.
        for c in Channel::KNOWN {
            let standard = match c {
                Channel::DrivableArea | Channel::LaneBoundaries | Channel::OtherAgents | Channel::AgentFronts | Channel::Ego | Channel::Waypoint | Channel::LightRed | Channel::LightYellow | Channel::LightGreen => true,
                Channel::LaneCentres | Channel::OncomingLanes | Channel::OncomingLanesNet | Channel::YieldLines => false,
            };
            assert_eq!(Channel::STANDARD.contains(&c), standard, "{c:?}");
        }
        assert_eq!(Channel::KNOWN[..Channel::STANDARD.len()], Channel::STANDARD);
        assert_eq!(Channel::KNOWN.len(), Channel::STANDARD.len() + 4);
    }

    #[test]
    fn names_round_trip() {
        for c in Channel::KNOWN {
            assert_eq!(Channel::from_name(c.name()), Some(c));
        }
    }

    #[test]
    fn rejects_bad_specs() {
        let names = vec!["ego".to_string()];
        assert!(RasterSpec::new(0, 64, 0.5, 32.0, 32.0, &names).is_err());
        assert!(RasterSpec::new(64, 64, f64::NAN, 32.0, 32.0, &names).is_err());
        assert!(RasterSpec::new(64, 64, 0.5, 70.0, 32.0, &names).is_err());
        let e = RasterSpec::new(64, 64, 0.5, 32.0, 32.0, &["ego".into(), "lidar".into()]).unwrap_err();
        assert!(e.message.contains("unknown raster channel 'lidar'"));
        assert!(RasterSpec::new(64, 64, 0.5, 32.0, 32.0, &["ego".into(), "ego".into()]).is_err());
        assert_eq!(RasterSpec::new(64, 64, 0.6, 32.0, 44.0, &RasterSpec::standard().channel_names()).unwrap(), RasterSpec::standard());
    }
}
