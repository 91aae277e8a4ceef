//! The calibration shot stream: where the board is placed for each shot, and each camera's
//! view of it with its blur, gain and sensor noise. [`crate::writer`] writes these views as
//! `calibration/<camera>/shotNN.png`; calibration checks (the root `tests/calib_sim.rs` and
//! `examples/calib_sim_check.rs`) take them from here, for the simulator's own shots or for
//! another number of shots, and so never need a copy of the simulator's sampling.

use crate::BOARD;
use crate::boards;
use crate::cameras::SimCamera;
use crate::simulation::Simulation;
use crate::streams::{self, rng_for};
use glam::DVec3;
use jawkit_geometry::Pose;
use rand::RngExt;

/// The board poses (T_world_from_board) of `shots` shots of [`BOARD`] around `target`, drawn
/// from the calibration stream of `seed`; fewer only when the cameras leave no room.
pub(crate) fn place_boards(
    seed: u64,
    cams: &[SimCamera],
    target: DVec3,
    shots: usize,
) -> Vec<Pose> {
    let mut rng = rng_for(seed, streams::CALIBRATION, u64::MAX);
    boards::board_poses(&BOARD, cams, target, shots, &mut rng)
}

impl Simulation {
    /// T_world_from_board of each of the [`crate::CALIBRATION_SHOTS`] shots the capture holds.
    pub fn board_poses(&self) -> &[Pose] {
        &self.board_poses
    }

    /// The board poses the simulator would place for `shots` shots instead of
    /// [`crate::CALIBRATION_SHOTS`] (the same placement and random stream; its first shots are not
    /// in general the capture's, since the mix of shared shots and close-ups depends on the
    /// count). Fewer than `shots` only when the cameras leave no room.
    pub fn place_boards(&self, shots: usize) -> Vec<Pose> {
        place_boards(self.opts.seed, &self.cams, self.board_target, shots)
    }

    /// Camera `c`'s grey view (row-major, `width × height` bytes) of the board at `board`,
    /// rendered with the blur, gain and sensor noise of shot number `shot`'s random stream:
    /// for the capture's own shots, `calibration_view(s, &self.board_poses()[s], c)` gives
    /// exactly the pixels of `calibration/<camera>/shot<s>.png`.
    pub fn calibration_view(&self, shot: usize, board: &Pose, c: usize) -> Vec<u8> {
        let mut rng = rng_for(self.opts.seed, streams::CALIBRATION, (shot * 16 + c) as u64);
        let blur = rng.random_range(0.5..1.0);
        let gain = rng.random_range(0.85..1.1);
        let noise = self.actor.noise.sensor_noise * 0.6;
        boards::render_board(&BOARD, &self.cams[c], board, blur, noise, gain, &mut rng)
    }
}

#[cfg(test)]
mod tests {
    use crate::{SimOptions, Simulation};

    #[test]
    fn placing_the_capture_s_count_again_gives_its_shots() {
        let opts = SimOptions {
            frames: 2,
            size: (160, 90),
            ..Default::default()
        };
        let s = Simulation::new("tiny", &opts).unwrap();
        assert_eq!(s.place_boards(crate::CALIBRATION_SHOTS), s.board_poses());
        let v = s.calibration_view(3, &s.board_poses()[3], 1);
        assert_eq!(v.len(), 160 * 90);
        assert_eq!(v, s.calibration_view(3, &s.board_poses()[3], 1));
    }
}
