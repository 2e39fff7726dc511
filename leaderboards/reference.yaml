# The paper's reported numbers (paper/vid2wam.tex), as data.
# Success rates are percentages; each table names the tex label it was copied from.
# `v2w leaderboard` shows these as reference rows, marked "(paper)", beside what
# the results database actually recorded. Do not edit numbers without the tex.

libero:
  source: tab:libero
  caption: Average task success rates (%) across the four LIBERO suites (novel = split 8/9).
  rows:
    - {regime: low-data, method: "pi0.5", spatial: 91.2, object: 95.6, goal: 84.4, long: 76.4, avg: 86.9}
    - {regime: low-data, method: Motus, spatial: 93.0, object: 94.4, goal: 85.0, long: 78.4, avg: 87.7}
    - {regime: low-data, method: Fast-WAM, spatial: 89.6, object: 97.8, goal: 82.8, long: 78.8, avg: 87.3}
    - {regime: low-data, method: Vid2WAM, spatial: 93.0, object: 98.6, goal: 87.6, long: 79.4, avg: 89.7}
    - {regime: novel, split: "8/9", method: "pi0.5", spatial: 77.2, object: 80.2, goal: 78.4, long: 75.8, avg: 77.9}
    - {regime: novel, split: "8/9", method: Motus, spatial: 77.4, object: 72.2, goal: 68.8, long: 69.8, avg: 72.1}
    - {regime: novel, split: "8/9", method: Fast-WAM, spatial: 76.8, object: 79.0, goal: 77.8, long: 73.0, avg: 76.7}
    - {regime: novel, split: "8/9", method: Vid2WAM, spatial: 79.4, object: 79.4, goal: 79.2, long: 75.2, avg: 78.3}

libero_plus:
  source: tab:libero_plus_results
  caption: "Average task success rates (%) on LIBERO-Plus per suite and perturbation (novel = split 8/9). The Catalog column says where every row's variants come from: official (10,030) = the paper's rows, on every official LIBERO-Plus variant; official = a measured row on official LIBERO-Plus ids (its suite's seeded subsample of the 7,045 that run with LIBERO's assets: no light, backgrounds of object only); procedural = a measured row on our own procedural catalog (v2w_envs/liberoplus/catalog.yaml)."
  rows:
    - {regime: low-data, method: Motus, spatial: 34.2, object: 35.4, goal: 29.4, long: 12.4, camera: 2.5, robot: 29.5, language: 53.3, light: 38.1, background: 31.0, noise: 6.0, layout: 38.2, overall: 27.9}
    - {regime: low-data, method: Fast-WAM, spatial: 39.8, object: 54.0, goal: 14.6, long: 25.8, camera: 8.5, robot: 22.5, language: 49.5, light: 57.8, background: 32.1, noise: 23.3, layout: 45.6, overall: 33.6}
    - {regime: low-data, method: Vid2WAM, spatial: 50.0, object: 55.0, goal: 27.8, long: 23.0, camera: 8.2, robot: 31.2, language: 57.9, light: 71.6, background: 36.8, noise: 23.7, layout: 48.8, overall: 39.0}
    - {regime: novel, split: "8/9", method: Motus, spatial: 52.2, object: 44.0, goal: 31.8, long: 39.6, camera: 4.7, robot: 51.6, language: 66.3, light: 63.8, background: 46.2, noise: 18.7, layout: 47.7, overall: 41.9}
    - {regime: novel, split: "8/9", method: Fast-WAM, spatial: 48.0, object: 59.6, goal: 37.0, long: 38.6, camera: 24.1, robot: 42.5, language: 64.2, light: 67.2, background: 39.0, noise: 34.6, layout: 52.7, overall: 45.8}
    - {regime: novel, split: "8/9", method: Vid2WAM, spatial: 52.4, object: 60.2, goal: 41.4, long: 38.6, camera: 28.5, robot: 42.8, language: 67.7, light: 67.5, background: 39.7, noise: 42.4, layout: 51.6, overall: 48.1}

libero_split_sensitivity:
  source: tab:libero_different_task
  caption: Sensitivity to novel-task selection on LIBERO (full benchmark, success %).
  rows:
    - {split: "0/1", method: Fast-WAM, spatial: 82.4, object: 79.8, goal: 76.4, long: 75.6, avg: 78.6}
    - {split: "0/1", method: Vid2WAM, spatial: 94.2, object: 92.6, goal: 76.2, long: 71.8, avg: 83.7}
    - {split: "3/6", method: Fast-WAM, spatial: 73.0, object: 79.2, goal: 77.6, long: 76.4, avg: 76.6}
    - {split: "3/6", method: Vid2WAM, spatial: 75.6, object: 84.4, goal: 76.2, long: 74.2, avg: 77.6}
    - {split: "8/9", method: Fast-WAM, spatial: 76.8, object: 79.0, goal: 77.8, long: 73.0, avg: 76.7}
    - {split: "8/9", method: Vid2WAM, spatial: 79.4, object: 79.4, goal: 79.2, long: 75.2, avg: 78.3}

libero_withheld:
  source: tab:libero_novel_success
  caption: Success rates (%) on the withheld LIBERO target tasks only.
  rows:
    - {split: "0/1", method: Fast-WAM, spatial: 29.0, object: 1.0, goal: 0.0, long: 0.0, avg: 7.5}
    - {split: "0/1", method: Vid2WAM, spatial: 90.0, object: 63.0, goal: 0.0, long: 0.0, avg: 38.3}
    - {split: "3/6", method: Fast-WAM, spatial: 0.0, object: 0.0, goal: 0.0, long: 0.0, avg: 0.0}
    - {split: "3/6", method: Vid2WAM, spatial: 1.0, object: 26.0, goal: 1.0, long: 0.0, avg: 7.0}
    - {split: "8/9", method: Fast-WAM, spatial: 0.0, object: 0.0, goal: 0.0, long: 0.0, avg: 0.0}
    - {split: "8/9", method: Vid2WAM, spatial: 2.0, object: 2.0, goal: 4.0, long: 1.0, avg: 2.3}

libero_plus_split_sensitivity:
  source: tab:libero_plus_split_sensitivity
  caption: "Sensitivity to novel-task selection on LIBERO-Plus (full benchmark, success %). Catalog: as in the LIBERO-Plus table (official (10,030): the paper; official: official ids, a subsample; procedural: ours)."
  rows:
    - {split: "0/1", method: Fast-WAM, spatial: 58.4, object: 61.2, goal: 39.4, long: 37.4, camera: 28.2, robot: 36.1, language: 60.0, light: 70.5, background: 54.5, noise: 39.6, layout: 58.7, overall: 49.1}
    - {split: "0/1", method: Vid2WAM, spatial: 60.2, object: 63.2, goal: 37.2, long: 39.8, camera: 24.8, robot: 40.0, language: 66.3, light: 76.5, background: 48.4, noise: 40.6, layout: 58.7, overall: 50.1}
    - {split: "3/6", method: Fast-WAM, spatial: 40.6, object: 56.6, goal: 30.2, long: 36.4, camera: 13.2, robot: 37.5, language: 52.3, light: 64.2, background: 43.0, noise: 32.9, layout: 48.4, overall: 41.0}
    - {split: "3/6", method: Vid2WAM, spatial: 45.0, object: 53.6, goal: 40.2, long: 35.0, camera: 15.1, robot: 38.3, language: 63.2, light: 70.9, background: 40.1, noise: 31.8, layout: 49.8, overall: 43.5}
    - {split: "8/9", method: Fast-WAM, spatial: 48.0, object: 59.6, goal: 37.0, long: 38.6, camera: 24.1, robot: 42.5, language: 64.2, light: 67.2, background: 39.0, noise: 34.6, layout: 52.7, overall: 45.8}
    - {split: "8/9", method: Vid2WAM, spatial: 52.4, object: 60.2, goal: 41.4, long: 38.6, camera: 28.5, robot: 42.8, language: 67.7, light: 67.5, background: 39.7, noise: 42.4, layout: 51.6, overall: 48.1}

libero_plus_withheld:
  source: tab:libero_plus_novel_success
  caption: "Success rates (%) on the withheld LIBERO-Plus target tasks only. Catalog: as in the LIBERO-Plus table (official (10,030): the paper; official: official ids, a subsample; procedural: ours)."
  rows:
    - {split: "0/1", method: Fast-WAM, spatial: 51.0, object: 1.0, goal: 0.0, long: 0.0, avg: 13.0}
    - {split: "0/1", method: Vid2WAM, spatial: 69.0, object: 34.0, goal: 0.0, long: 0.0, avg: 25.8}
    - {split: "3/6", method: Fast-WAM, spatial: 0.0, object: 0.0, goal: 1.0, long: 0.0, avg: 0.3}
    - {split: "3/6", method: Vid2WAM, spatial: 2.0, object: 9.0, goal: 2.0, long: 0.0, avg: 3.3}
    - {split: "8/9", method: Fast-WAM, spatial: 1.0, object: 2.0, goal: 1.0, long: 0.0, avg: 1.0}
    - {split: "8/9", method: Vid2WAM, spatial: 2.0, object: 12.0, goal: 5.0, long: 0.0, avg: 4.8}

ablation:
  source: tab:libero_Ablation
  caption: Ablations on LIBERO, low-data regime (success %).
  rows:
    - {method: Fast-WAM, spatial: 89.6, object: 97.8, goal: 82.8, long: 78.8, avg: 87.3}
    - {method: Vid2WAM, spatial: 93.0, object: 98.6, goal: 87.6, long: 79.4, avg: 89.7}
    - {method: Dual Action DiT, spatial: 92.2, object: 97.8, goal: 85.8, long: 80.6, avg: 89.1}
    - {method: No Adapter, spatial: 93.8, object: 97.6, goal: 84.2, long: 78.4, avg: 88.5}
    - {method: Pseudo Action Only, spatial: 90.4, object: 96.0, goal: 85.0, long: 74.0, avg: 86.4}
    - {method: Future Latent Only, spatial: 92.8, object: 98.2, goal: 86.4, long: 75.2, avg: 88.2}
    - {method: Teacher Policy, spatial: 76.0, object: 85.2, goal: 65.6, long: 58.2, avg: 71.3}

latency:
  source: tab:latency
  caption: Inference latency (ms per policy call) on a single RTX 4090 GPU.
  device: RTX 4090
  rows:
    - {method: Fast-WAM, params: 5B, mean_ms: 209.1, std_ms: 4.7, min_ms: 204.8, max_ms: 220.2}
    - {method: Vid2WAM, params: 5B, mean_ms: 212.5, std_ms: 11.7, min_ms: 199.0, max_ms: 227.8}
    - {method: Teacher Policy, params: 14B, mean_ms: 4894.5, std_ms: 106.6, min_ms: 4785.8, max_ms: 4998.9}
    - {method: "pi0.5", params: 3.3B, mean_ms: 76.7, std_ms: 0.4, min_ms: 76.2, max_ms: 77.6}
    - {method: Motus, params: 8B, mean_ms: 2414.9, std_ms: 22.8, min_ms: 2380.0, max_ms: 2456.3}
