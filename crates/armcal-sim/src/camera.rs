//! What a simulated camera reports: [`SimCamera`] renders the bench where the simulated arm really is
//! (an [`armcal_hw::Camera`], measured by the same vision stage as a webcam's frames), and
//! [`NoiseSensor`] is the camera-less stand-in that reports the true tool or cube position with the
//! bench's noise model instead of rendering.

use std::time::Duration;

use armcal_hw::{Camera, Frame, HwError};
use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::bench::Bench;
use crate::error::SimError;
use crate::measure::{camera_covariance, camera_noise};
use crate::world::{Table, TrueArm};

/// σ of the noise model's cube position on the table plane, metres.
pub const CUBE_SIGMA_M: f64 = 0.0005;

/// The simulated webcam: each grab renders the bench with the true arm where it really is and the
/// table's objects; frame `k` (from 1) gets the noise seed `first_seed + k`.
#[derive(Debug)]
pub struct SimCamera {
    bench: Bench,
    arm: TrueArm,
    table: Table,
    seed: u64,
}

impl SimCamera {
    /// The camera of `bench` looking at `arm` and `table`.
    pub fn new(bench: Bench, arm: TrueArm, table: Table, first_seed: u64) -> Self {
        Self {
            bench,
            arm,
            table,
            seed: first_seed,
        }
    }
}

fn device(e: SimError) -> HwError {
    HwError::Device {
        source: Box::new(e),
    }
}

impl Camera for SimCamera {
    fn grab(&mut self) -> Result<Frame, HwError> {
        self.seed = self.seed.wrapping_add(1);
        let boxes: Vec<_> = self
            .table
            .cube_now(&self.arm)
            .map_err(device)?
            .into_iter()
            .collect();
        let dirs = self.arm.approach_dirs();
        let frame = self
            .bench
            .render(
                self.arm.kinematics(),
                &self.arm.joints(),
                Some(&dirs),
                &boxes,
                self.seed,
            )
            .map_err(device)?;
        let (w, h) = frame.image.dimensions();
        let out = Frame::new(
            w,
            h,
            frame.image.into_raw(),
            self.arm.clock().now().as_secs_f64(),
        )?;
        // A bench whose webcam sends JPEG: the file, and the subsampling its header gives.
        Ok(match frame.encoded {
            Some(jpeg) => {
                let (across, down) = armcal_vision::decode::chroma_sampling(&jpeg).factors();
                out.with_chroma_subsampling(across, down).with_jpeg(jpeg)
            }
            None => out,
        })
    }
}

/// What the noise model reports for the tool.
#[derive(Debug, Clone, PartialEq)]
pub enum ToolReading {
    /// The true tool position plus camera noise, with the noise covariance.
    Seen {
        /// Tool position in the world frame, metres.
        position_m: Point3<f64>,
        /// Its covariance, m².
        covariance: Matrix3<f64>,
    },
    /// The tool is outside the camera's view (see [`Bench::noise_model_sees`]).
    NotInView,
    /// The frame was lost at random (the bench's `reject_probability`).
    NotDetected,
}

/// The camera-less stand-in for a rendered camera: the true positions plus the bench's camera noise.
#[derive(Debug)]
pub struct NoiseSensor {
    bench: Bench,
    arm: TrueArm,
    table: Table,
    rng: ChaCha8Rng,
    frame_delay: Duration,
}

impl NoiseSensor {
    /// The noise model of `bench` seeing `arm` and `table`; each reading takes `frame_delay` of real time.
    pub fn new(bench: Bench, arm: TrueArm, table: Table, seed: u64, frame_delay: Duration) -> Self {
        Self {
            bench,
            arm,
            table,
            rng: ChaCha8Rng::seed_from_u64(seed),
            frame_delay,
        }
    }

    /// The tool where the true arm is now, as the camera-noise model reports it.
    pub fn read_tool(&mut self) -> Result<ToolReading, SimError> {
        if !self.frame_delay.is_zero() {
            std::thread::sleep(self.frame_delay);
        }
        let p = self.arm.tool_position()?;
        if !self.bench.noise_model_sees(&p) {
            return Ok(ToolReading::NotInView);
        }
        let noise = &self.bench.noise;
        if noise.reject_probability > 0.0
            && self
                .rng
                .random_bool(noise.reject_probability.clamp(0.0, 1.0))
        {
            return Ok(ToolReading::NotDetected);
        }
        let camera = self.bench.camera_position();
        Ok(ToolReading::Seen {
            position_m: p + camera_noise(&p, &camera, noise, &mut self.rng),
            covariance: camera_covariance(&p, &camera, noise.sigma_along_m, noise.sigma_across_m),
        })
    }

    /// The cube's centre plus [`CUBE_SIGMA_M`] on the table plane, if it lies on the table.
    pub fn locate_cube(&mut self) -> Option<Point3<f64>> {
        let c = self.table.cube_on_table()?;
        let g = |rng: &mut ChaCha8Rng| -> f64 { StandardNormal.sample(rng) };
        let e = Vector3::new(g(&mut self.rng), g(&mut self.rng), 0.0) * CUBE_SIGMA_M;
        Some(c + e)
    }
}
