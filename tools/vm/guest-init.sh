#!/busybox/busybox sh
# /init of the vcan VM (tools/vm/vcan-test.sh builds the initramfs around it): loads the CAN
# stack, mounts the host's /usr, source tree and build dir over virtio-9p at their host paths,
# creates vcan0 and vcan1 and runs tools/vm/guest-tests.sh; then powers off. Anything that
# goes wrong ends in a poweroff too, so qemu never waits for its timeout.
/busybox/busybox mount -t proc proc /proc
/busybox/busybox --install -s /busybox
export PATH=/busybox
. /vm.conf
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
ln -s /proc/self/fd /dev/fd  # bash process substitution
mount -t tmpfs tmp /tmp
mount -t tmpfs run /run
die() {
  echo "guest-init: $*"
  poweroff -f
}
for m in $(cat /modules.list); do
  insmod "/modules/$m" || die "insmod $m failed"
done
opts=trans=virtio,version=9p2000.L,msize=262144
mount -t 9p -o "$opts,ro,cache=loose" usr /usr || die "cannot mount the host's /usr"
mkdir -p "$SRC" "$BUILD"
mount -t 9p -o "$opts,ro,cache=loose" src "$SRC" || die "cannot mount $SRC"
if [ "$BUILD_SHARE" = 1 ]; then  # the build dir is not inside the source tree
  mount -t 9p -o "$opts,ro,cache=loose" build "$BUILD" || die "cannot mount $BUILD"
fi
mount -t 9p -o "$opts,cache=none" out /out || die "cannot mount the results dir"
cut -d' ' -f1 /proc/uptime >/out/boot_s
echo "guest-init: CAN stack loaded and host shares mounted at $(cat /out/boot_s) s of uptime"
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/busybox
export HOME=/tmp TMPDIR=/tmp
ip link set lo up
for i in vcan0 vcan1; do
  ip link add dev "$i" type vcan || die "ip link add $i type vcan failed"
  ip link set "$i" up || die "ip link set $i up failed"
done
cd "$SRC" && bash "$GUEST_SCRIPT" /out
sync
poweroff -f
