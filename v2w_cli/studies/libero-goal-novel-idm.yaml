# The LIBERO-Goal novel-regime study (v2w_cli/studies/libero-goal-novel.yaml, REPRODUCTION.md
# section 4a) with the action IDM at the paper's ValAcc bar in the loop: `idm_config: libero-idm`
# (width-32 trunk, idm.project, 20000 steps; ValAcc 78.3-82.3% over three seeds in
# leaderboards/tables/idm_libero.md). The state IDM, the teacher and the students keep `tiny`.
# Used by `bash benchmarks/study_libero_ladder.sh` (benchmarks/reproduce.py --config ...).
# CPU-scale study (leaderboards/REPRODUCTION.md), LIBERO-Goal novel regime, split 8/9:
# withheld "put the wine bottle on top of the cabinet" (8) and "turn on the stove" (9):
# first frames and instructions only. Seen: tasks 0, 2-6 with 10 scripted-expert demos
# each (tasks 1 and 7 are left out: the scripted expert solves them 2/10 and 0/10).
# LIBERO-Goal keeps one fixed scene, so a small student can leave the floor here.
# Evaluation on init states 40-44, held out from demos (0-15) and teacher first frames (0-9).
# Used by `python benchmarks/reproduce.py --config v2w_cli/studies/libero-goal-novel.yaml`.
name: study-libero-goal-novel-idm
benchmark: libero
suite: goal
split: "8/9"
regime: novel
seen_tasks: [0, 2, 3, 4, 5, 6]
withheld_tasks: [8, 9]
demos_per_task: 10
image_size: 64
model_config: tiny
idm_config: libero-idm
first_frame_trials: 10
# As in the paper's novel regime, the teacher rolls out from the withheld tasks' first
# frames only (10 init states each); a LIBERO oracle rollout costs ~10-20 s here.
seen_first_frames: none
eval_trials: 5
eval_trial_start: 40
eval_workers: 1       # one evaluation process a lane: the study shares a 2-core machine
policies: [expert, fastwam, vid2wam, vid2wam-oracle]
# 300 steps leave the tiny student at 0% on LIBERO (the LIBERO-Object run); 2000 do not.
student_overrides: [student.train.steps=2000]
