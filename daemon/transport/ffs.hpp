// SPDX-License-Identifier: BSD-3-Clause
//
// FfsPhone: the phone's end of the USB phone bridge as a Linux USB gadget function
// (FunctionFS), so the bridge can be tested against the real kernel USB stack (dummy_hcd in
// the VM rig) and a Linux board can stand in for a phone on the bench. The interface has the
// descriptors of PROTOCOL.md "USB phone bridge" (vendor class 0xFF/0x4C/0x01, bulk IN + OUT).
//
// run(): on every ENABLE (host configured us) a new stream: Hello (seq 1), then VioPose
// samples at `rate` Hz (seq counting up) until `count` were sent in all, reading the host's
// frames meanwhile on another thread. A DISABLE or failed write (cable out: ESHUTDOWN) ends
// the stream; the next ENABLE starts another. Prints one JSON line of counters at the end.
#pragma once

#include <csignal>
#include <cstdint>
#include <string>
#include <utility>

namespace lodestone::transport
{

class FfsPhone
{
      public:
	/// @param dir the mounted functionfs instance (ep0 inside)
	explicit FfsPhone(std::string dir);
	~FfsPhone();
	FfsPhone(const FfsPhone &) = delete;
	FfsPhone &operator=(const FfsPhone &) = delete;

	/// Open ep0 and write descriptors and strings. @return 0 or -errno
	int start() noexcept;
	/// The Hello's device id (default "phone-usb") and token (default none), for a
	/// lodestoned that checks tokens
	void set_identity(std::string device, std::string token)
	{
		device_ = std::move(device);
		token_ = std::move(token);
	}
	/// Serve until @p count VIO samples went out or @p end_us (steady clock µs) or @p stop.
	/// @return exit status: 0 all sent, 1 not
	int run(std::uint64_t count, double rate, std::uint64_t end_us,
		volatile std::sig_atomic_t &stop) noexcept;

      private:
	std::string dir_;
	std::string device_ = "phone-usb", token_;
	int ep0_ = -1;
};

} // namespace lodestone::transport
