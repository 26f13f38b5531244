# Here, around a GPU call whose tree and carry would pass the 64 MiB a call may send (docs/GPU.md):
#   on           leave experiments/results/ (the kept results, which no call reads) out of
#                the working tree with git's sparse checkout, so that it does not travel;
#   off          bring it back, byte for byte (the files stay tracked throughout: nothing is
#                deleted in the index, whatever is committed meanwhile);
#   size [PATH]  what a call would send: the files of the working tree git does not ignore, and
#                each PATH to carry, in bytes and in KiB of disk blocks (a limit may count
#                blocks: 63.5 MiB of bytes can be 65.1 MiB of blocks).
# Turn it off before unpacking a call's files: they go under experiments/results/.
# Usage: bash experiments/device/slim_tree.sh on|off|size [PATH...]
set -euo pipefail
travelling_files() {  # PATH...: NUL-separated, the tree's files that exist, then each PATH's (du counts a file once)
  git ls-files -z --cached --others --exclude-standard | while IFS= read -r -d '' f; do
    if [ -f "$f" ]; then printf '%s\0' "$f"; fi; done
  for path in "$@"; do find "$path" -type f -print0; done
}
mode=${1:-}
[ $# -gt 0 ] && shift
case $mode in
  on) git sparse-checkout set --no-cone '/*' '!/experiments/results/'
      echo "experiments/results/ left out of the working tree: 'bash $0 off' brings it back" ;;
  off) git sparse-checkout disable
       echo "the whole working tree is back" ;;
  size) travelling_files "$@" | xargs -0 -r du -b | awk '{n += $1} END {printf "%d bytes (%.1f MiB)", n, n / 2^20}'
        travelling_files "$@" | xargs -0 -r du -k \
          | awk '{n += $1} END {printf ", %d KiB of disk blocks (%.1f MiB); a call may send 64 MiB\n", n, n / 1024}' ;;
  *) echo "usage: bash $0 on|off|size [PATH...] (not '${mode}')" >&2; exit 2 ;;
esac
