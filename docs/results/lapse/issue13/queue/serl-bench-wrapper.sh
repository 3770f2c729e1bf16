#!/usr/bin/env bash
# Jobs of the methods added in this session run on the new build; the issue-13 Lapse/Offline jobs
# keep the build they started with (same numbers across seeds).
case " $* " in
  *" --algo fpt "*|*" --algo rl-gan "*|*" --algo pad "*) exec /work/ev/bin/serl-bench-new "$@";;
  *) exec /work/ev/bin/serl-bench-old "$@";;
esac
