use zpm::Problem;
use zpm::plan::Plan;
use zpm_solver::Settings;

#[test]
#[ignore]
fn scratch() {
    let f = std::env::var("ZPM_PROBLEM").unwrap_or("problems/yaw90.json".into());
    let its: usize = std::env::var("ITS").map(|s| s.parse().unwrap()).unwrap_or(200);
    let p = Problem::load(std::path::Path::new(&f)).unwrap();
    let h = if std::env::var_os("ZPM_GN").is_some() { zpm_solver::HessianModel::Objective } else { zpm_solver::HessianModel::Lagrangian }; let s = Settings { verbose: true, max_iterations: its, hessian: h, ..Settings::default() };
    let plan = Plan::solve(&p, None, None, &s);
    let sol = &plan.solution;
    eprintln!("{:?} iters {} obj {} peak nodes {} timing {:?}", sol.status, sol.iterations, plan.objective_si(), plan.peak_nodes_nms(), sol.timing);
}
