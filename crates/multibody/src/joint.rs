//! Joints between marker frames of two bodies (or a body and the ground).
//!
//! A joint connects marker `i` (on `body_i`, or the ground when `None`) and
//! marker `j` (on `body_j`). Marker axes `x, y, z` are fixed in their body. At
//! assembly the two markers coincide (origins and axes). The joint axis is the
//! marker `z` axis. Holonomic equations `Φ(q) = 0` per kind (`d = P_j − P_i`):
//!
//! | kind        | equations                                              | rows |
//! |-------------|--------------------------------------------------------|------|
//! | spherical   | `d = 0`                                                | 3    |
//! | revolute    | `d = 0`, `z_i·x_j = 0`, `z_i·y_j = 0`                  | 5    |
//! | universal   | `d = 0`, `z_i·x_j = 0` (cross arms: `z_i` on i, `x_j` on j) | 4 |
//! | cylindrical | `x_i·d = y_i·d = 0`, `z_i·x_j = z_i·y_j = 0`           | 4    |
//! | prismatic   | cylindrical + `x_i·y_j = 0`                            | 5    |
//! | fixed       | `d = 0`, `z_i·x_j = z_i·y_j = x_i·y_j = 0`             | 6    |
//!
//! Joint coordinates (used by limits and drivers): the revolute/cylindrical
//! angle `θ = atan2((x_i × x_j)·z_i, x_i·x_j)` \[rad\] and the prismatic/
//! cylindrical slide `s = z_i·d` \[m\].
//!
//! Optional limits ([`JointLimit`]) are penalty forces on the joint coordinate,
//! evaluated with the other force elements (see `force::joint_limit`).

use crate::body::{BodyId, State};
use crate::kinematics::{point, Attach, Dir, Kin};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Index of a joint, in the order of [`SystemBuilder::add_joint`](crate::SystemBuilder::add_joint).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct JointId(pub usize);

/// Kind of kinematic pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rigid connection (0 relative DOF).
    Fixed,
    /// Rotation about the marker `z` axis (1 DOF).
    Revolute,
    /// Translation along the marker `z` axis (1 DOF).
    Prismatic,
    /// Ball joint (3 rotational DOF).
    Spherical,
    /// Rotation about and translation along marker `z` (2 DOF).
    Cylindrical,
    /// Hooke joint: body i spins about marker `z`, body j about marker `x` (2 DOF).
    Universal,
}

/// A frame fixed in a body (or in the ground).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Origin relative to the body reference point, body frame \[m\]; world if ground.
    pub position: Vector3<f64>,
    /// Marker axes relative to the body frame; world if ground.
    pub orientation: UnitQuaternion<f64>,
}

/// Where the joint frame is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointFrame {
    /// One frame given in world coordinates at assembly; both markers are
    /// created there from the bodies' initial poses.
    World {
        /// Frame origin, world \[m\].
        origin: Vector3<f64>,
        /// Frame axes, world.
        orientation: UnitQuaternion<f64>,
    },
    /// Explicit markers, each in its own body's frame.
    Markers {
        /// Marker on body i (or ground).
        i: Marker,
        /// Marker on body j (or ground).
        j: Marker,
    },
}

/// One-sided penalty limit on the joint coordinate (angle \[rad\] for revolute,
/// slide \[m\] for prismatic and cylindrical). Ignored on other kinds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// Lower bound of the coordinate.
    pub lower: f64,
    /// Upper bound of the coordinate.
    pub upper: f64,
    /// Penalty stiffness [N/m] or [N·m/rad].
    pub stiffness: f64,
    /// Penalty damping [N·s/m] or [N·m·s/rad], active only beyond a bound.
    pub damping: f64,
    /// Penetration over which the damping ramps from 0 to full with a cubic
    /// step (Adams IMPACT `dmax`), so the load is continuous [m or rad].
    pub damping_depth: f64,
}

/// Definition of a joint.
#[derive(Debug, Clone)]
pub struct JointDef {
    /// Name used in reports and errors.
    pub name: String,
    /// Kind of pair.
    pub kind: JointKind,
    /// First body; `None` is the ground.
    pub body_i: Option<BodyId>,
    /// Second body; `None` is the ground.
    pub body_j: Option<BodyId>,
    /// Location of the markers.
    pub frame: JointFrame,
    /// Optional limit on the joint coordinate.
    pub limit: Option<JointLimit>,
}

impl JointDef {
    /// Joint located by a world frame whose `z` axis is `axis` (any unit
    /// vector; `x` is chosen perpendicular to it).
    pub fn world(
        name: impl Into<String>,
        kind: JointKind,
        body_i: Option<BodyId>,
        body_j: Option<BodyId>,
        origin: Vector3<f64>,
        axis: Vector3<f64>,
    ) -> Self {
        let orientation =
            UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        JointDef {
            name: name.into(),
            kind,
            body_i,
            body_j,
            frame: JointFrame::World {
                origin,
                orientation,
            },
            limit: None,
        }
    }

    /// Adds a limit on the joint coordinate.
    pub fn with_limit(mut self, limit: JointLimit) -> Self {
        self.limit = Some(limit);
        self
    }
}

/// A marker resolved to the COM frame of its body.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResolvedMarker {
    /// Body index, `None` for ground.
    pub body: Option<usize>,
    /// Origin from the COM, body frame \[m\] (world for ground).
    pub s: Vector3<f64>,
    /// Axes as columns `[x y z]`, body frame (world for ground).
    pub axes: Matrix3<f64>,
}

impl ResolvedMarker {
    /// The marker origin as a body-fixed point.
    pub fn origin(&self) -> Attach {
        Attach {
            body: self.body,
            s: self.s,
        }
    }

    /// Marker axis `k` (0 = x, 1 = y, 2 = z) as a body-fixed direction.
    pub fn axis(&self, k: usize) -> Dir {
        Dir {
            body: self.body,
            e: self.axes.column(k).into_owned(),
        }
    }

    /// Marker axes as world columns at the current state.
    fn world_axes(&self, kin: &Kin) -> Matrix3<f64> {
        match self.body {
            Some(b) => kin.rot[b] * self.axes,
            None => self.axes,
        }
    }
}

/// A joint after build.
#[derive(Debug, Clone)]
pub(crate) struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub mi: ResolvedMarker,
    pub mj: ResolvedMarker,
    pub limit: Option<JointLimit>,
    /// First constraint row of this joint.
    pub row0: usize,
    /// Number of rows.
    pub rows: usize,
}

impl JointKind {
    /// Number of constraint equations of the kind.
    pub fn equations(self) -> usize {
        match self {
            JointKind::Fixed => 6,
            JointKind::Revolute | JointKind::Prismatic => 5,
            JointKind::Spherical => 3,
            JointKind::Cylindrical | JointKind::Universal => 4,
        }
    }

    /// Whether a rotational joint coordinate exists.
    pub fn has_angle(self) -> bool {
        matches!(self, JointKind::Revolute | JointKind::Cylindrical)
    }

    /// Whether a translational joint coordinate exists.
    pub fn has_slide(self) -> bool {
        matches!(self, JointKind::Prismatic | JointKind::Cylindrical)
    }
}

/// Joint coordinates and their rates for one joint.
pub(crate) struct JointCoords {
    /// `θ = atan2((x_i × x_j)·z_i, x_i·x_j)` \[rad\].
    pub angle: f64,
    /// `θ̇ = (ω_j − ω_i)·z_i` [rad/s].
    pub angle_rate: f64,
    /// `s = z_i·d` \[m\].
    pub slide: f64,
    /// `ṡ = (ω_i × z_i)·d + z_i·(v_Pj − v_Pi)` [m/s].
    pub slide_rate: f64,
    /// Joint axis `z_i`, world.
    pub z_i: Vector3<f64>,
    /// Origin of marker j, world \[m\].
    pub p_j: Vector3<f64>,
}

/// Coordinates of `joint` at the state `st`.
pub(crate) fn joint_coords(joint: &Joint, st: &State, kin: &Kin) -> JointCoords {
    let ai = joint.mi.world_axes(kin);
    let pi = point(st, kin, &joint.mi.origin());
    let aj = joint.mj.world_axes(kin);
    let pj = point(st, kin, &joint.mj.origin());
    let (xi, zi) = (ai.column(0).into_owned(), ai.column(2).into_owned());
    let xj = aj.column(0).into_owned();
    let d = pj.p - pi.p;
    JointCoords {
        angle: xi.cross(&xj).dot(&zi).atan2(xi.dot(&xj)),
        angle_rate: (pj.w - pi.w).dot(&zi),
        slide: zi.dot(&d),
        slide_rate: pi.w.cross(&zi).dot(&d) + zi.dot(&(pj.vel - pi.vel)),
        z_i: zi,
        p_j: pj.p,
    }
}
