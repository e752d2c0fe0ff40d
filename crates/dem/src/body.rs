//! Kinematic rigid bodies driven by the coupling (or by a prescribed motion).
//!
//! A body is kinematic within a DEM step: particle–body contacts use an
//! infinite body mass (m* = mₚ), and the body's pose is set, not integrated.
//! The forces particles exert on a body are summed into an
//! [`IntervalWrench`] about the body reference point (its position).

use crate::geometry::Surface;
use crate::material::{Material, PairProperties};
use nalgebra::{UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// Index of a body in a [`crate::world::World`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BodyId(pub usize);

/// Position \[m\] and orientation (unit quaternion, body → world) of a body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Reference point (body-frame origin) in the world \[m\].
    pub position: V3,
    /// Rotation from the body frame to the world frame.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// Pose at `position` with identity orientation.
    pub fn at(position: V3) -> Self {
        Pose {
            position,
            orientation: UnitQuaternion::identity(),
        }
    }

    /// Interpolates linearly in position and by slerp in orientation,
    /// `s` ∈ [0, 1].
    pub fn interpolate(&self, end: &Pose, s: f64) -> Pose {
        Pose {
            position: self.position + (end.position - self.position) * s,
            orientation: self
                .orientation
                .try_slerp(&end.orientation, s, 1e-12)
                .unwrap_or(if s < 0.5 {
                    self.orientation
                } else {
                    end.orientation
                }),
        }
    }
}

/// Pose and velocities of a body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    /// Pose.
    pub pose: Pose,
    /// Velocity of the reference point [m/s].
    pub linear_velocity: V3,
    /// Angular velocity in the world frame [rad/s].
    pub angular_velocity: V3,
}

impl BodyState {
    /// A body at rest at `pose`.
    pub fn at_rest(pose: Pose) -> Self {
        BodyState {
            pose,
            linear_velocity: V3::zeros(),
            angular_velocity: V3::zeros(),
        }
    }

    /// Velocity [m/s] of the body-fixed point at world position `p`.
    #[inline]
    pub fn point_velocity(&self, p: &V3) -> V3 {
        self.linear_velocity + self.angular_velocity.cross(&(p - self.pose.position))
    }
}

/// How a body moves during [`crate::world::World::advance`].
pub enum BodyMotion {
    /// Never moves (container walls).
    Static,
    /// Coupled: over each `advance` call the pose is interpolated between
    /// the interval start state and the target set by
    /// [`crate::world::World::set_body_target`] (linear position, slerp
    /// orientation; contact velocities interpolated linearly between the start
    /// and end velocities). Without a new target the body holds its pose.
    Coupled,
    /// Moves with its current linear and angular velocity (no coupling).
    ConstantVelocity,
    /// State given as a function of simulation time t \[s\] (no coupling).
    Prescribed(Box<dyn Fn(f64) -> BodyState + Send + Sync>),
}

/// Mean and peak loads of the particles on a body over one `advance` call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IntervalWrench {
    /// Mean force = impulse ÷ interval time \[N\].
    pub force: [f64; 3],
    /// Mean torque about the body reference point [N·m].
    pub torque: [f64; 3],
    /// Largest instantaneous |F| in the interval \[N\].
    pub peak_force: f64,
    /// Impulse ∫F dt [N·s].
    pub impulse: [f64; 3],
    /// Angular impulse ∫τ dt about the reference point [N·m·s].
    pub angular_impulse: [f64; 3],
    /// Interval time \[s\].
    pub duration: f64,
}

#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct WrenchAccumulator {
    pub impulse: V3,
    pub angular_impulse: V3,
    pub peak: f64,
    pub duration: f64,
    pub last_force: V3,
    pub last_torque: V3,
}

impl WrenchAccumulator {
    pub fn wrench(&self) -> IntervalWrench {
        let inv = if self.duration > 0.0 {
            1.0 / self.duration
        } else {
            0.0
        };
        let f = self.impulse * inv;
        let t = self.angular_impulse * inv;
        IntervalWrench {
            force: [f.x, f.y, f.z],
            torque: [t.x, t.y, t.z],
            peak_force: self.peak,
            impulse: [self.impulse.x, self.impulse.y, self.impulse.z],
            angular_impulse: [
                self.angular_impulse.x,
                self.angular_impulse.y,
                self.angular_impulse.z,
            ],
            duration: self.duration,
        }
    }
}

/// A kinematic rigid body with a surface.
pub struct Body {
    /// Shape in the body frame.
    pub surface: Box<dyn Surface>,
    /// Elastic material of the body (its own E, ν).
    pub material: Material,
    /// Particle–body interaction properties.
    pub pair: PairProperties,
    /// Current state.
    pub state: BodyState,
    /// Motion mode.
    pub motion: BodyMotion,
    pub(crate) interval_start: BodyState,
    pub(crate) interval_end: BodyState,
    pub(crate) wrench: WrenchAccumulator,
}

impl Body {
    /// A body with `surface`, `material` and particle–body `pair`
    /// properties at `state`, moving per `motion`.
    pub fn new(
        surface: Box<dyn Surface>,
        material: Material,
        pair: PairProperties,
        state: BodyState,
        motion: BodyMotion,
    ) -> Self {
        Body {
            surface,
            material,
            pair,
            state,
            motion,
            interval_start: state,
            interval_end: state,
            wrench: WrenchAccumulator::default(),
        }
    }

    /// Sets the state at fraction `s` of an advance spanning
    /// `[t0, t0 + duration]`, time `t` \[s\].
    pub(crate) fn update_state(&mut self, s: f64, t: f64, dt: f64) {
        match &self.motion {
            BodyMotion::Static => {
                self.state.linear_velocity = V3::zeros();
                self.state.angular_velocity = V3::zeros();
            }
            // The interval's last step is at the commanded end state
            // exactly (a + (b − a)·1 may differ from b by rounding), so its
            // forces are those of the state `World::advance` leaves.
            BodyMotion::Coupled if s >= 1.0 => self.state = self.interval_end,
            BodyMotion::Coupled => {
                let a = &self.interval_start;
                let b = &self.interval_end;
                self.state = BodyState {
                    pose: a.pose.interpolate(&b.pose, s),
                    linear_velocity: a.linear_velocity
                        + (b.linear_velocity - a.linear_velocity) * s,
                    angular_velocity: a.angular_velocity
                        + (b.angular_velocity - a.angular_velocity) * s,
                };
            }
            BodyMotion::ConstantVelocity => {
                let w = self.state.angular_velocity;
                self.state.pose.position += self.state.linear_velocity * dt;
                self.state.pose.orientation =
                    UnitQuaternion::from_scaled_axis(w * dt) * self.state.pose.orientation;
            }
            BodyMotion::Prescribed(f) => {
                self.state = f(t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Plane;

    /// 0.3 + (0.9 − 0.3)·1 is 0.9000000000000001: the last step of an
    /// interval must still see the commanded end pose.
    #[test]
    fn coupled_body_is_at_its_commanded_end_state_on_an_intervals_last_step() {
        let pose = |x: f64, angle: f64| Pose {
            position: V3::new(x, 0.0, 0.0),
            orientation: UnitQuaternion::from_scaled_axis(V3::new(0.0, 0.0, angle)),
        };
        let material = Material {
            density: 7800.0,
            shear_modulus: 80e9,
            poisson: 0.3,
        };
        let pair = PairProperties {
            restitution: 0.5,
            friction: 0.3,
            rolling_friction: 0.0,
            surface_energy: 0.0,
        };
        let mut b = Body::new(
            Box::new(Plane::new(V3::zeros(), V3::z())),
            material,
            pair,
            BodyState::at_rest(pose(0.3, 0.1)),
            BodyMotion::Coupled,
        );
        b.interval_end = BodyState {
            pose: pose(0.9, 0.7),
            linear_velocity: V3::new(0.7, 0.0, 0.0),
            angular_velocity: V3::new(0.0, 0.0, 0.1),
        };
        assert_ne!(0.3 + (0.9 - 0.3) * 1.0, 0.9);
        b.update_state(1.0, 1.0, 0.5);
        assert_eq!(b.state, b.interval_end);
        b.update_state(0.5, 0.5, 0.5);
        assert!((b.state.pose.position.x - 0.6).abs() < 1e-15);
    }
}
