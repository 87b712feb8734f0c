use roam_rl::agent::Agent;
use roam_rl::td3::{Td3, Td3Config};
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::trainer::*;
use roam_sim::Pendulum;
struct P;
impl Observer for P {
    fn on_eval(&mut self, r: &EvalRecord) { eprintln!("eval step {} ret {:.1}", r.env_step, r.mean_return); }
    fn on_learner(&mut self, r: &LearnerRecord) { if r.updates % 5000 == 0 { eprintln!("  upd {} ups {:.0} cl {:.3} q {:.2}", r.updates, r.updates_per_sec, r.critic_loss, r.q_mean); } }
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let algo = args[1].clone(); let h: usize = args[2].parse().unwrap(); let steps: u64 = args[3].parse().unwrap(); let seed: u64 = args[4].parse().unwrap();
    let lr: f32 = args.get(5).map(|s| s.parse().unwrap()).unwrap_or(1e-3);
    let threads: usize = args.get(6).map(|s| s.parse().unwrap()).unwrap_or(1);
    let mut agent: Box<dyn Agent> = if algo == "td3" {
        Box::new(Td3::new(3, 1, Td3Config { hidden: vec![h, h], actor_lr: lr, critic_lr: lr, threads, ..Default::default() }, seed))
    } else { Box::new(Ddpg::new(3, 1, DdpgConfig { hidden: vec![h, h], actor_lr: lr, critic_lr: lr, threads, ..Default::default() }, seed)) };
    let cfg = TrainerConfig { steps, seed, ..Default::default() };
    let s = train(&mut Pendulum::default(), &mut Pendulum::default(), agent.as_mut(), None, &cfg, &mut P).unwrap();
    eprintln!("final {:.1} wall {:.1}s updates {}", s.final_eval.mean_return, s.wall_seconds, s.updates);
}
