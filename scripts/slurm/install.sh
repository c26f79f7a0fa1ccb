#!/usr/bin/env bash
# Debian's Slurm (slurm-wlm: slurmctld, slurmd, sbatch, ...) and munge, for the Slurm test and
# scripts/slurm/local-cluster.sh. Needs apt-get as root; says so and fails otherwise.
set -euo pipefail
if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null; then
  exit 0
fi
if ! command -v apt-get >/dev/null || [ "$(id -u)" != 0 ]; then
  echo "scripts/slurm/install.sh: installing slurm-wlm and munge needs apt-get as root" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get -o DPkg::Lock::Timeout=900 install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1 ||
  { apt-get -o DPkg::Lock::Timeout=900 update >/dev/null && apt-get -o DPkg::Lock::Timeout=900 install -y --no-install-recommends slurm-wlm munge >/dev/null; }
