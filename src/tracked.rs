//! A stored `tracking.poses` row as the tracker's frame result: what the tracking stage reads
//! back as the next frame's start, and what the smoothing stage smooths. It lives here because
//! `jawkit-track` knows no tables and `jawkit-tables` no tracker, and no stage imports another.

use anyhow::{Context as _, Result};
use jawkit_table::Batch;
use jawkit_tables::tracking::PoseRow;
use jawkit_track::{Flag, JawFrame, Seed, TrackCamera};

/// The calibrated cameras of a `calibration.cameras` table (its row order), each with its
/// exposure offset ([`TrackCamera::exposure_offset`]: minus the `subframe` of the
/// `synchronisation.offsets` table `offsets`).
pub fn track_cameras(cameras: &Batch, offsets: &Batch) -> Result<Vec<TrackCamera>> {
    let mut cams: Vec<TrackCamera> = jawkit_tables::cameras::read_cameras(cameras)?
        .into_iter()
        .map(|(name, camera)| TrackCamera::new(name, camera))
        .collect();
    let names: Vec<&str> = cams.iter().map(|c| c.name.as_str()).collect();
    let subframes = jawkit_tables::cameras::offsets_in_order(
        &jawkit_tables::cameras::read_subframes(offsets)?,
        &names,
    )?;
    for (c, s) in cams.iter_mut().zip(subframes) {
        c.exposure_offset = -s;
    }
    Ok(cams)
}

/// Each of `cameras`' integer offsets of a `synchronisation.offsets` table, in their order
/// (synchronised frame k is camera c's frame k + offset\[c\]).
pub fn frame_offsets(cameras: &[TrackCamera], offsets: &Batch) -> Result<Vec<i64>> {
    let names: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
    jawkit_tables::cameras::offsets_in_order(
        &jawkit_tables::cameras::read_offsets(offsets)?,
        &names,
    )
}

/// A capture's masks by synchronised frame, as the tracker reads them: each camera's own
/// frame through the synchronisation's offsets.
pub struct FrameMasks {
    capture: jawkit_capture::Capture,
    /// The calibrated cameras, each with its exposure offset ([`track_cameras`]).
    pub cameras: Vec<TrackCamera>,
    offsets: Vec<i64>,
}

impl FrameMasks {
    /// The capture folder `folder` seen through `calibration.cameras` and
    /// `synchronisation.offsets`.
    pub fn open(folder: &std::path::Path, cameras: &Batch, offsets: &Batch) -> Result<FrameMasks> {
        let cameras = track_cameras(cameras, offsets)?;
        let offsets = frame_offsets(&cameras, offsets)?;
        Ok(FrameMasks {
            capture: jawkit_capture::Capture::open(folder)?,
            cameras,
            offsets,
        })
    }

    /// Synchronised frame `frame`'s masks, `[jaw][camera]` (`None` where a camera has none).
    pub fn load(&self, frame: i64) -> Result<[Vec<Option<jawkit_render::Mask>>; 2]> {
        let names: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
        let [u, l] = crate::bench::load_masks(&self.capture, &names, &self.offsets, frame, 1)
            .with_context(|| format!("the masks of synchronised frame {frame}"))?;
        let first =
            |v: Vec<Vec<Option<jawkit_render::Mask>>>| v.into_iter().next().unwrap_or_default();
        Ok([first(u), first(l)])
    }
}

/// The paper energy of `jaw` at `pose` on one frame's masks (camera order), each camera seen
/// at its exposure through `motion` (the jaw's motion from the frame before); none where no
/// camera has a mask. An error names the frame and the jaw.
pub fn score_pose(
    tracker: &jawkit_track::Tracker,
    jaw: &jawkit_track::JawModel,
    masks: &[Option<jawkit_render::Mask>],
    (frame, pose): (i64, &jawkit_geometry::Pose),
    motion: Option<&jawkit_geometry::Pose>,
) -> Result<Option<jawkit_track::energy::Energy>> {
    let refs: Vec<Option<&jawkit_render::Mask>> = masks.iter().map(Option::as_ref).collect();
    if refs.iter().all(Option::is_none) {
        return Ok(None); // skipped: no camera to score it in
    }
    let e = tracker
        .energy_at(jaw, &refs, pose, motion)
        .with_context(|| format!("frame {frame}, {} jaw", jaw.name))?;
    Ok(Some(e))
}

/// The row as a [`JawFrame`] (no evaluation count: the table keeps none), handing on its own
/// pose and area error (see [`seeded_frame`] for an item's first-pass fit).
pub fn jaw_frame(r: &PoseRow) -> Result<JawFrame> {
    Ok(JawFrame {
        pose: r.pose,
        energy: r.energy,
        area_error_pct: r.area_error_pct,
        iterations: u32::try_from(r.iterations).unwrap_or(u32::MAX),
        evaluations: 0,
        flag: Flag::parse(&r.flag)?,
        cameras: r.cameras.clone(),
        mask_px: u64::try_from(r.mask_px).unwrap_or(0),
        curvature: r.curvature,
        seed: Seed {
            pose: r.pose,
            area_error_pct: r.area_error_pct,
            energy: r.energy,
        },
    })
}

/// The frame's seed as the tracking stage stores it in an item (the inverse of
/// [`seeded_frame`]'s use of it).
pub fn item_seed(f: &JawFrame) -> jawkit_tables::tracking::ItemSeed {
    jawkit_tables::tracking::ItemSeed {
        pose: f.seed.pose,
        area_error_pct: f.seed.area_error_pct,
        energy: f.seed.energy,
    }
}

/// The row as a [`JawFrame`] that hands on `seed` (the first pass' fit that the tracking
/// stage stores beside the reported pose in each item, `jawkit_tables::tracking::ItemSeed`).
pub fn seeded_frame(r: &PoseRow, seed: &jawkit_tables::tracking::ItemSeed) -> Result<JawFrame> {
    Ok(JawFrame {
        seed: Seed {
            pose: seed.pose,
            area_error_pct: seed.area_error_pct,
            energy: seed.energy,
        },
        ..jaw_frame(r)?
    })
}
