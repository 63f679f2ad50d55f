// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone recording list --store FILE.db
// lodestone recording export --store FILE.db --session ID --out FILE.lsr
//     Write a session recording as a frame stream (session/recording.hpp), the input of
//     `lodestone replay --format lodestone --trace FILE.lsr` — on any machine, including the
//     Pi Zero build, which has no SQLite.
#include <cstdio>

#include "cli/common.hpp"
#include "io/error.hpp"
#include "store/store.hpp"

namespace lodestone::cli
{

int cmd_recording(int argc, char **argv)
{
	const std::string sub = argc >= 3 ? argv[2] : "";
	if (sub == "list") {
		const Args a("lodestone recording list", argc, argv, 3, {{"store", true}});
		store::Store st(a.required("store"), store::Store::Mode::read_only);
		std::printf("session,device,started_us,map_version,bytes\n");
		for (auto id : st.recorded_sessions()) {
			const auto r = st.recording(id);
			if (r) {
				std::printf("s%llu,%s,%llu,%u,%zu\n",
					    static_cast<unsigned long long>(id), r->device.c_str(),
					    static_cast<unsigned long long>(r->started_us),
					    r->map_version, r->frames.size());
			}
		}
		return 0;
	}
	if (sub == "export") {
		const Args a("lodestone recording export", argc, argv, 3,
			     {{"store", true}, {"session", true}, {"out", true}});
		const std::string sid = a.required("session");
		unsigned long long id = 0;
		if (!io::parse_uint(!sid.empty() && sid[0] == 's' ? sid.substr(1) : sid, id)) {
			throw UsageError(
				"lodestone recording export: --session: expected s12 or 12");
		}
		store::Store st(a.required("store"), store::Store::Mode::read_only);
		const auto r = st.recording(id);
		if (!r) {
			throw io::InputError(a.required("store"), 0,
					     "no recording of session s" + std::to_string(id));
		}
		FILE *f = std::fopen(a.required("out").c_str(), "wb");
		if (!f) {
			throw io::InputError(a.required("out"), 0, "cannot create");
		}
		const bool ok =
			std::fwrite(r->frames.data(), 1, r->frames.size(), f) == r->frames.size();
		if (std::fclose(f) != 0 || !ok) {
			throw io::InputError(a.required("out"), 0, "write failed");
		}
		return 0;
	}
	throw UsageError("usage: lodestone recording list --store FILE.db | export --store FILE.db "
			 "--session ID --out FILE.lsr");
}

} // namespace lodestone::cli
