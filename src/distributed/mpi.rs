//! [`Comm`] over MPI (rsmpi over Open MPI), for `mpirun -np N volstudio … --distributed`.

use super::Comm;
use mpi::traits::*;

/// The MPI world of this process; MPI is finalised when it is dropped.
pub struct World {
    world: mpi::topology::SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

impl World {
    /// Initialises MPI (once per process).
    pub fn init() -> Result<World, super::DistributedError> {
        let universe = mpi::initialize().ok_or_else(|| super::DistributedError::Comm {
            phase: "starting MPI".into(),
            message: "MPI was already initialised in this process".into(),
        })?;
        Ok(World {
            world: universe.world(),
            _universe: universe,
        })
    }

    /// Ends the whole job at once (every rank), with `code`.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

impl Comm for World {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    /// A standard-mode send: it may wait until the message is being received.
    fn send(&self, to: usize, data: &[u8]) -> Result<(), String> {
        self.world.process_at_rank(to as i32).send(data);
        Ok(())
    }

    fn recv(&self, from: usize) -> Result<Vec<u8>, String> {
        Ok(self.world.process_at_rank(from as i32).receive_vec::<u8>().0)
    }

    fn exchange(&self, to: usize, data: &[u8], from: usize) -> Result<Vec<u8>, String> {
        let world = &self.world;
        Ok(mpi::request::scope(|scope| {
            let req = world.process_at_rank(to as i32).immediate_send(scope, data);
            let (got, _) = world.process_at_rank(from as i32).receive_vec::<u8>();
            req.wait();
            got
        }))
    }

    fn all_max(&self, v: &[f64]) -> Result<Vec<f64>, String> {
        let mut out = vec![0.0; v.len()];
        self.world
            .all_reduce_into(v, &mut out[..], mpi::collective::SystemOperation::max());
        Ok(out)
    }
}
