#!/usr/bin/env bash
# Regenerates docs/results/lapse/README.md and docs/results/table1.md (+ plots) from the committed run folders
# with `serl-bench report` (the binary built from this checkout). Lapse = the paper preset (runs/ridge6-*);
# Offline on HalfCheetah and Ant seeds 3-4 = offline-b-* (the pi_0 of those seeds, issue13/README.md, fourth session).
set -euo pipefail
cd "$(dirname "$0")/../../.."
bin=target/release/serl-bench
I=docs/results/lapse/issue13/runs
B=docs/results/baselines/runs
offline=$(ls -d $B/offline-{hopper,walker2d}-s[0-4] $B/offline-{halfcheetah,ant}-s[0-2] $B/offline-b-*)
lapse="$I/ridge6-hopper-s* $I/ridge6-walker2d-s* $I/ridge6-halfcheetah-s* $I/ridge6-ant-s*"
ablations="$I/ridge6-no-offline-* $I/no-recon-*"
{
  cat docs/results/lapse/README.head.md
  echo
  echo '```sh'
  echo "docs/results/lapse/regenerate.sh   # serl-bench report <the folders below>"
  echo '```'
  echo
  $bin report $lapse $offline $ablations
  echo
  echo "Run folders: Lapse \`issue13/runs/ridge6-<task>-s<seed>\`, \`--no-offline\` \`issue13/runs/ridge6-no-offline-*\`,"
  echo "\`--no-recon\` \`issue13/runs/no-recon-*\`, Offline \`../baselines/runs/offline-*\` (HalfCheetah and Ant seeds 3–4: \`offline-b-*\`)."
} > docs/results/lapse/README.md
baselines=$(ls -d $B/*/ | grep -v -E '/offline-' | sed 's#/$##' | while read d; do [ -f $d/results.json ] && echo $d; done)
$bin report $lapse $offline $baselines --table1 docs/results/table1.md > /dev/null
