# The paper's numbers, for the report to set beside this world's (forgeplus_eval.report).
# Source: ../shared/reference/forge-plus-paper.tex (FORGE-plus); each entry cites its table
# (by its LaTeX label) or the sentence it comes from. Rates are fractions; forces in N.
# Nothing here is used to run or judge anything: it is only printed next to our results.
gates:  # table tab:gates (Robotiq 2F-140 clean gates, 256 episodes per class unless noted) and the line after it
  source: "table tab:gates (+ learned release row) and section 5.2's first paragraph (Franka)"
  rows:
    robotiq_2f140/abs_gear/pinned: {episodes: 256, success: 256, breaks: 0, bad_releases: 0, peak_mean_n: 15.7, peak_p95_n: 18.5, peak_max_n: 20.1}
    robotiq_2f140/steel_gear/pinned: {episodes: 256, success: 256, breaks: 0, bad_releases: 0, peak_mean_n: 35.7, peak_p95_n: 59.3, peak_max_n: 69.6}
    robotiq_2f140/abs_gear/table_pick: {episodes: 64, success: 64, breaks: 0, bad_releases: 0, peak_mean_n: 5.4, peak_max_n: 5.8}
    franka_hand/abs_gear/pinned: {episodes: 200, success: 200, breaks: 0, peak_mean_n: 13.8, peak_p95_n: 15.9, peak_max_n: 17.6}
budget:  # table tab:budget (fragile ABS gear, Franka hand, ~200 episodes per cell)
  source: "table tab:budget"
  rows:
    supervisor: {label: "Ours (LLM, identity-only)", f_max_n: 10, success_rate: 1.000, breakage_rate: 0.000, peak_mean_n: 14.9, peak_p95_n: 16.8, peak_max_n: 20.2, over_budget: "0/200"}
    oracle: {label: "Oracle (F_break - 5)", f_max_n: 33, success_rate: 0.502, breakage_rate: 0.498, peak_mean_n: 33.9, peak_p95_n: 44.9, peak_max_n: 53.8, over_budget: "0/201"}
    fixed: {label: "Fixed global", f_max_n: 60, success_rate: 0.000, breakage_rate: 1.000, peak_mean_n: 34.6, peak_p95_n: 42.2, peak_max_n: 47.1, over_budget: "205/205"}
    no_ceiling: {label: "No ceiling", f_max_n: 120, success_rate: 0.000, breakage_rate: 0.000, over_budget: "200/200", note: "zero episode completions: no descent to contact"}
recovery:  # table tab:sweep (fragile ABS gear, 5 mm in-grip slip, 25 episodes per cell)
  source: "table tab:sweep; step caps 1600 steps (2F-140) and 700 (Franka)"
  robotiq_2f140:
    supervisor: {success: 10, breaks: 3, timeouts: 12, attempts_mean: 3.56, peak_mean_n: 23.0, peak_max_n: 48.3}
    vision_proxy: {success: 7, breaks: 3, timeouts: 15, attempts_mean: 3.88, peak_mean_n: 19.0, peak_max_n: 43.6}
    rules: {success: 0, breaks: 0, timeouts: 25, attempts_mean: 5.00, peak_mean_n: 12.5, peak_max_n: 18.0}
    press_harder: {success: 0, breaks: 0, timeouts: 25, attempts_mean: 5.00, peak_mean_n: 11.3, peak_max_n: 16.5}
    none: {success: 0, breaks: 5, timeouts: 20, attempts_mean: 0, peak_mean_n: 10.2, peak_max_n: 50.5}
  franka_hand:
    supervisor: {success: 16, breaks: 3, timeouts: 6, peak_mean_n: 23.2, peak_max_n: 31.5}
    vision_proxy: {success: 8, breaks: 0, timeouts: 17, peak_mean_n: 15.0, peak_max_n: 31.6}
    rules: {success: 0, breaks: 0, timeouts: 25, peak_mean_n: 0.0, peak_max_n: 0.0}
    press_harder: {success: 1, breaks: 24, timeouts: 0, peak_mean_n: 36.1, peak_max_n: 44.8}
    none: {success: 0, breaks: 0, timeouts: 25, peak_mean_n: 0.0, peak_max_n: 0.0}
bottle:  # section 5.1 (the rim-wedge recovery episodes)
  source: "section 5.1: 9/9 headless recovery episodes seat the fragile bottle (Franka), 2-3 attempts, 0 breaks; jam caught at 16.1 N against a 23.3 N break; robust class caught at ~17 N against 180 N"
  rows:
    franka_hand/glass_bottle: {episodes: 9, success: 9, breaks: 0, attempts: "2-3"}
