#!/usr/bin/env bash
# One worker lane: waits for WAITPID (if given), then runs the unclaimed jobs of jobs-LANE.txt
# (name|args) in order; serl-bench resumes an interrupted run folder. Usage: lane2.sh LANE [WAITPID]
set -u
EV=/work/ev; SB=$EV/bin/serl-bench; CACHE=$EV/cache
cd $EV
[ -n "${2:-}" ] && while kill -0 $2 2>/dev/null; do sleep 10; done
while true; do
  job=""
  while IFS= read -r line; do
    [ -z "$line" ] && continue; case "$line" in \#*) continue;; esac
    name=${line%%|*}
    if [ ! -e claims/$name ]; then echo "$1" > claims/$name; job=$line; break; fi
  done < jobs-$1.txt
  [ -z "$job" ] && break
  name=${job%%|*}; args=${job#*|}
  echo "$(date -u +%FT%TZ) lane $1 start $name: $args" >> $EV/lanes.log
  start=$(date +%s)
  /usr/bin/time -v -o runs/$name.time $SB $args --out runs/$name --cache $CACHE > logs/$name.log 2>&1
  rc=$?
  echo "$(date -u +%FT%TZ) lane $1 end $name rc=$rc $(( $(date +%s) - start )) s" >> $EV/lanes.log
  if [ $rc -eq 0 ]; then echo ok > done/$name; else echo "rc=$rc" > done/$name.failed; fi
  $EV/sync.sh
done
