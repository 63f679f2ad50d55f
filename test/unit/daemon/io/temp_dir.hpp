// SPDX-License-Identifier: BSD-3-Clause
// A temporary folder for file-format tests: created under $TMPDIR (or /tmp), removed with
// everything in it when the object goes.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <stdlib.h> // mkdtemp
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace lodestone::test
{

class TempDir
{
      public:
	TempDir()
	{
		const char *base = std::getenv("TMPDIR");
		std::string tmpl = std::string(base && *base ? base : "/tmp") + "/lodestone-XXXXXX";
		if (!mkdtemp(tmpl.data())) {
			std::perror("mkdtemp");
			std::abort();
		}
		path_ = tmpl;
	}
	~TempDir()
	{
		std::error_code ec;
		std::filesystem::remove_all(path_, ec);
	}
	TempDir(const TempDir &) = delete;
	TempDir &operator=(const TempDir &) = delete;

	const std::string &path() const
	{
		return path_;
	}
	std::string operator/(const std::string &name) const
	{
		return path_ + "/" + name;
	}

      private:
	std::string path_;
};

/// Write @p text to @p path exactly (binary, no newline translation).
inline void write_text(const std::string &path, const std::string &text)
{
	std::ofstream f(path, std::ios::binary | std::ios::trunc);
	f << text;
}

inline std::string read_text(const std::string &path)
{
	std::ifstream f(path, std::ios::binary);
	return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

} // namespace lodestone::test
