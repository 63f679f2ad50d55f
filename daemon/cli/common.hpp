// SPDX-License-Identifier: BSD-3-Clause
#pragma once

#include <string>
#include <vector>

#include "cli/args.hpp"
#include "core/estimator.hpp"

namespace lodestone::cli
{

/// Estimator options shared by every command that localizes: --particles, --seed, --scalar.
EstimatorConfig estimator_config(const Args &a);

/// A one-line progress display on stderr when it is a terminal (quiet otherwise).
class Progress
{
      public:
	explicit Progress(std::string label);
	~Progress();
	void operator()(double fraction);

      private:
	std::string label_;
	bool tty_;
	int last_ = -1;
};

/// Whether two beacon layouts are one site's frame. A map is of one frame: layouts that share no
/// beacon, or whose common beacons are a median of more than 1 m apart, are another site's
/// (@c other_site, with @c why naming a beacon and both files); one beacon more than 0.1 m off in
/// an otherwise matching layout (moved, or surveyed again) is listed in @c moved.
struct FrameCheck {
	bool other_site = false;
	std::string why;
	std::vector<std::string> moved;
};
FrameCheck compare_frames(const std::vector<BeaconPos> &a, const std::string &a_file,
			  const std::vector<BeaconPos> &b, const std::string &b_file);

int cmd_replay(int argc, char **argv);
int cmd_map(int argc, char **argv);
int cmd_eval(int argc, char **argv);
int cmd_demo(int argc, char **argv);
/// Draw `lodestone eval`'s figures from its plot data into @p dir (python3 + eval/plots.py);
/// false, with a message on stderr, when that fails.
bool draw_plots(const std::string &data, const std::string &dir, bool quiet);
#ifdef LODESTONE_HAVE_STORE
int cmd_device(int argc, char **argv);
int cmd_beacon(int argc, char **argv);
int cmd_phone(int argc, char **argv);
int cmd_recording(int argc, char **argv);
int cmd_console(int argc, char **argv);
#endif

} // namespace lodestone::cli
