//! The DEM server as several MPI ranks (`dem.ranks`): every rank builds the
//! same world from the scene and the cached bed (the orchestrator prepares
//! the bed before it starts the servers, on one process), then steps its
//! slab of it as a [`DistributedWorld`]. Rank 0 is the protocol endpoint:
//! before each coupling interval it sends every other rank the bodies'
//! targets and the step count ([`Order`]); the wrenches it publishes are
//! the sums across the ranks in the order of one process, so they are
//! bitwise those of a single DEM process.
//!
//! A rank that dies takes the launcher and with it the run down: the
//! launcher (`mpirun`) names the rank in the server's log, and the
//! orchestrator reports the DEM server's exit.

use cosim_dem::domain::Comm;
use cosim_dem::world::DistributedWorld;
use cosim_dem::{BodyId, BodyState, Pose, World};
use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// How often a rank checks that its launcher still runs.
const LAUNCHER_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// Ends this process when its parent, the launcher, is gone: a rank blocked
/// in a collective call would otherwise wait for ever.
pub fn watch_launcher(rank: i32) {
    let launcher = std::os::unix::process::parent_id();
    std::thread::spawn(move || loop {
        std::thread::sleep(LAUNCHER_POLL);
        if std::os::unix::process::parent_id() != launcher {
            eprintln!("DEM rank {rank}: the launcher (pid {launcher}) is gone; stopping");
            std::process::exit(1);
        }
    });
}

/// [`Comm`] over an MPI communicator.
pub struct MpiComm {
    comm: SimpleCommunicator,
}

/// Displacements of consecutive blocks of `counts` elements.
fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |at, &c| {
            let d = *at;
            *at += c;
            Some(d)
        })
        .collect()
}

/// `buf` cut into blocks of `counts` bytes.
fn split(buf: &[u8], counts: &[Count]) -> Vec<Vec<u8>> {
    let mut at = 0usize;
    counts
        .iter()
        .map(|&c| {
            let b = buf[at..at + c as usize].to_vec();
            at += c as usize;
            b
        })
        .collect()
}

fn count(n: usize) -> Count {
    Count::try_from(n).expect("an MPI message under 2 GiB")
}

/// `bytes` in an allocation of at least one byte. An empty `Vec<u8>`
/// points at address 1, which OpenMPI reads as `MPI_IN_PLACE`.
fn allocated(bytes: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(bytes.len() + 1);
    v.extend_from_slice(bytes);
    v
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.comm.rank() as usize
    }

    fn size(&self) -> usize {
        self.comm.size() as usize
    }

    fn all_gather(&self, mine: &[u8]) -> Vec<Vec<u8>> {
        let mut counts = vec![0 as Count; self.size()];
        self.comm
            .all_gather_into(&count(mine.len()), &mut counts[..]);
        let displs = displacements(&counts);
        let mine = allocated(mine);
        // One byte more than received, so the buffer is never empty.
        let mut buf = vec![0u8; counts.iter().map(|&c| c as usize).sum::<usize>() + 1];
        {
            let mut part = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
            self.comm.all_gather_varcount_into(&mine[..], &mut part);
        }
        split(&buf, &counts)
    }

    fn all_to_all(&self, to: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let send_counts: Vec<Count> = to.iter().map(|b| count(b.len())).collect();
        let mut recv_counts = vec![0 as Count; self.size()];
        self.comm
            .all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        // One byte more than sent and received, so neither buffer is empty.
        let mut send: Vec<u8> = to.concat();
        send.push(0);
        let send_displs = displacements(&send_counts);
        let recv_displs = displacements(&recv_counts);
        let mut buf = vec![0u8; recv_counts.iter().map(|&c| c as usize).sum::<usize>() + 1];
        {
            let part = Partition::new(&send[..], &send_counts[..], &send_displs[..]);
            let mut into = PartitionMut::new(&mut buf[..], &recv_counts[..], &recv_displs[..]);
            self.comm.all_to_all_varcount_into(&part, &mut into);
        }
        split(&buf, &recv_counts)
    }

    fn sum_u32(&self, v: &mut [u32]) {
        let mine = v.to_vec();
        self.comm
            .all_reduce_into(&mine[..], v, SystemOperation::sum());
    }

    fn exclusive_sum_u32(&self, v: &mut [u32]) {
        let mine = v.to_vec();
        self.comm
            .exclusive_scan_into(&mine[..], v, SystemOperation::sum());
        // MPI leaves rank 0's result undefined.
        if self.comm.rank() == 0 {
            v.fill(0);
        }
    }

    fn send(&self, to: usize, data: &[u8]) {
        self.comm
            .process_at_rank(to as i32)
            .send(&allocated(data)[..]);
    }

    fn recv(&self, from: usize) -> Vec<u8> {
        self.comm.process_at_rank(from as i32).receive_vec::<u8>().0
    }
}

/// What rank 0 tells the others before each collective step of the server.
#[derive(Clone, Debug, PartialEq)]
pub enum Order {
    /// Move the coupled bodies to these targets (engine body, state) over
    /// `steps` steps, then report the energy.
    Advance {
        targets: Vec<(usize, BodyState)>,
        steps: usize,
    },
    /// Gather every particle (for rank 0's snapshot).
    Gather,
    /// The run is over.
    Stop,
}

impl Order {
    fn encode(&self) -> Vec<f64> {
        match self {
            Order::Stop => vec![0.0],
            Order::Gather => vec![2.0],
            Order::Advance { targets, steps } => {
                let mut v = vec![1.0, *steps as f64, targets.len() as f64];
                for (b, s) in targets {
                    let q = s.pose.orientation.quaternion();
                    v.push(*b as f64);
                    v.extend(s.pose.position.iter());
                    v.extend([q.w, q.i, q.j, q.k]);
                    v.extend(s.linear_velocity.iter());
                    v.extend(s.angular_velocity.iter());
                }
                v
            }
        }
    }

    fn decode(v: &[f64]) -> Order {
        if v[0] == 0.0 {
            return Order::Stop;
        }
        if v[0] == 2.0 {
            return Order::Gather;
        }
        let targets = v[3..]
            .chunks_exact(14)
            .map(|c| {
                let v3 = |k: usize| Vector3::new(c[k], c[k + 1], c[k + 2]);
                (
                    c[0] as usize,
                    BodyState {
                        pose: Pose {
                            position: v3(1),
                            orientation: UnitQuaternion::new_unchecked(Quaternion::new(
                                c[4], c[5], c[6], c[7],
                            )),
                        },
                        linear_velocity: v3(8),
                        angular_velocity: v3(11),
                    },
                )
            })
            .collect();
        Order::Advance {
            targets,
            steps: v[1] as usize,
        }
    }
}

/// A rank's distributed world and the channel of rank 0's orders.
pub struct Ranks {
    world: DistributedWorld,
    orders: SimpleCommunicator,
}

impl Ranks {
    /// This rank's part of `world` (the same on every rank of `comm`).
    pub fn new(world: World, comm: &SimpleCommunicator) -> Self {
        Ranks {
            world: DistributedWorld::new(
                world,
                Box::new(MpiComm {
                    comm: comm.duplicate(),
                }),
            ),
            orders: comm.duplicate(),
        }
    }

    /// The distributed world.
    pub fn world(&self) -> &DistributedWorld {
        &self.world
    }

    /// Every particle, in the order of one process (rank 0 orders the
    /// others to gather with it).
    pub fn gather(&self) -> cosim_dem::world::Particles {
        if self.orders.rank() == 0 {
            self.broadcast(Some(&Order::Gather));
        }
        self.world.gather().0
    }

    /// Rank 0's `order` on every rank (rank 0 passes it, the others
    /// `None`).
    pub fn broadcast(&self, order: Option<&Order>) -> Order {
        let root = self.orders.process_at_rank(0);
        let mut v = order.map(Order::encode).unwrap_or_default();
        let mut len = v.len() as u64;
        root.broadcast_into(&mut len);
        v.resize(len as usize, 0.0);
        root.broadcast_into(&mut v[..]);
        Order::decode(&v)
    }

    /// Carries out an [`Order::Advance`] (on every rank): the targets, the
    /// steps, the energy report. It runs on the calling thread, the one
    /// that initialised MPI, and its passes on rayon's global pool (sized to
    /// `dem.threads` by the server's start).
    pub fn advance(
        &mut self,
        targets: &[(usize, BodyState)],
        steps: usize,
    ) -> Result<cosim_dem::energy::EnergyReport, cosim_dem::stability::StabilityError> {
        for (b, s) in targets {
            self.world
                .set_body_target(BodyId(*b), s.pose, s.linear_velocity, s.angular_velocity);
        }
        self.world.advance(steps)?;
        Ok(self.world.step_energy())
    }

    /// The loop of a rank other than 0: carries out rank 0's orders until
    /// it says stop.
    pub fn follow(&mut self) {
        loop {
            match self.broadcast(None) {
                // Rank 0 reports the same error (every rank sees the same
                // sums).
                Order::Advance { targets, steps } => {
                    let _ = self.advance(&targets, steps);
                }
                Order::Gather => {
                    self.world.gather();
                }
                Order::Stop => return,
            }
        }
    }
}

impl Drop for Ranks {
    /// Rank 0 lets the others go when its server ends, however it ends.
    fn drop(&mut self) {
        if self.orders.rank() == 0 {
            self.broadcast(Some(&Order::Stop));
        }
    }
}
