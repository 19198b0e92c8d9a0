//! The halo exchange between ranks that are MPI processes (feature `mpi`): non-blocking
//! sends and receives of the packed halo values, one message per neighbour and field set.
//! Only the thread that steps the model calls MPI (`Threading::Funneled` suffices).

use super::{Halo, Subdomain};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Packed send and receive buffers, one per neighbour (kept between exchanges).
#[derive(Debug, Default)]
struct Buffers {
    send: Vec<Vec<f64>>,
    recv: Vec<Vec<f64>>,
}

/// The halo exchange of one MPI rank over `MPI_COMM_WORLD`.
#[derive(Debug)]
pub struct MpiHalo {
    pub(super) owned: Range<usize>,
    send: Vec<(usize, Vec<u32>)>,
    recv: Vec<(usize, Vec<u32>)>,
    buffers: Mutex<Buffers>,
    bytes_sent: AtomicU64,
    exchanges: AtomicU64,
}

impl MpiHalo {
    pub fn halo(sub: &Subdomain) -> Halo {
        Halo::Mpi(Arc::new(MpiHalo {
            owned: sub.owned_local.clone(),
            send: sub.send.clone(),
            recv: sub.recv.clone(),
            buffers: Mutex::new(Buffers {
                send: vec![Vec::new(); sub.send.len()],
                recv: vec![Vec::new(); sub.recv.len()],
            }),
            bytes_sent: AtomicU64::new(0),
            exchanges: AtomicU64::new(0),
        }))
    }

    /// Bytes this rank has sent, and the number of exchanges.
    pub fn traffic(&self) -> (u64, u64) {
        (
            self.bytes_sent.load(Ordering::Relaxed),
            self.exchanges.load(Ordering::Relaxed),
        )
    }

    pub(super) fn exchange(&self, fields: &mut [&mut [f64]]) {
        let world = SimpleCommunicator::world();
        let mut guard = self.buffers.lock().expect("halo buffers");
        let Buffers { send, recv } = &mut *guard;
        let mut bytes = 0;
        for ((_, list), b) in self.send.iter().zip(send.iter_mut()) {
            b.clear();
            for f in fields.iter() {
                b.extend(list.iter().map(|&i| f[i as usize]));
            }
            bytes += 8 * b.len() as u64;
        }
        for ((_, list), b) in self.recv.iter().zip(recv.iter_mut()) {
            b.resize(list.len() * fields.len(), 0.0);
        }
        mpi::request::multiple_scope(send.len() + recv.len(), |scope, requests| {
            for ((src, _), b) in self.recv.iter().zip(recv.iter_mut()) {
                let p = world.process_at_rank(*src as i32);
                requests.add(p.immediate_receive_into(scope, &mut b[..]));
            }
            for ((dst, _), b) in self.send.iter().zip(send.iter()) {
                let p = world.process_at_rank(*dst as i32);
                requests.add(p.immediate_send(scope, &b[..]));
            }
            let mut done = Vec::new();
            requests.wait_all(&mut done);
        });
        for ((_, list), b) in self.recv.iter().zip(recv.iter()) {
            let mut at = 0;
            for f in fields.iter_mut() {
                for &i in list {
                    f[i as usize] = b[at];
                    at += 1;
                }
            }
        }
        self.bytes_sent.fetch_add(bytes, Ordering::Relaxed);
        self.exchanges.fetch_add(1, Ordering::Relaxed);
    }
}
