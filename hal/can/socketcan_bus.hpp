#pragma once
// SocketCanBus: a linux AF_CAN raw socket bound to one interface (can0 on the robot, vcan0 for
// hardware-in-the-loop tests). Filters go to the kernel (CAN_RAW_FILTER); error frames are
// enabled (CAN_RAW_ERR_FILTER) so bus-off and error-passive reach state().
//
// An interface taken down (`ip link set vcan0 down`, a controller stopped by its driver) is
// bus-off too: receive() and send() return CanStatus::bus_off (last_errno() ENETDOWN) and
// state() is bus_off until a frame goes out or comes in again, which ends it. While the queue
// of the interface is full (ENOBUFS), send() retries in 0.5 ms sleeps until its deadline.
//
// On kernels without CAN (socket(PF_CAN) fails with EAFNOSUPPORT) open() fails and says so;
// kernel_has_can() lets tests skip with that reason.
#include <memory>
#include <span>
#include <string>

#include "hal/can/can_bus.hpp"

namespace relazy::hal::can {

class SocketCanBus final : public CanBus {
 public:
  static std::unique_ptr<SocketCanBus> open(const std::string& iface, std::string* error);
  ~SocketCanBus() override;

  CanStatus send(const CanFrame& frame, MonoNs deadline) override;
  CanStatus receive(CanFrame& out, std::int64_t timeout_ns) override;
  bool set_filters(std::span<const CanFilter> filters) override;
  int fd() const override { return fd_; }

 private:
  SocketCanBus() = default;
  void link_went_down();
  void link_up_again();
  int fd_ = -1;
  bool link_down_ = false;  // bus_off came from ENETDOWN, not from an error frame
};

// errno of socket(PF_CAN, SOCK_RAW, CAN_RAW): 0 when the kernel supports CAN, EAFNOSUPPORT
// when it has no AF_CAN at all.
int kernel_can_errno();

}  // namespace relazy::hal::can
