// SPDX-License-Identifier: BSD-3-Clause
//
// Input errors that name where they happened: "uwb.csv:1042: expected 19 columns, found 3".
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lodestone::io
{

class InputError : public std::runtime_error
{
      public:
	InputError(const std::string &file, std::size_t line, const std::string &what)
	    : std::runtime_error(file + (line ? ":" + std::to_string(line) : std::string()) + ": " +
				 what),
	      file_(file), line_(line)
	{
	}
	const std::string &file() const noexcept
	{
		return file_;
	}
	std::size_t line() const noexcept
	{
		return line_;
	}

      private:
	std::string file_;
	std::size_t line_;
};

/// Parse a whole field as a finite double; false if it is empty, has trailing junk, or is not
/// finite. Uses strtod, which is correctly rounded in glibc and musl alike.
bool parse_double(std::string_view s, double &out);
/// Parse a whole field as a non-negative integer.
bool parse_uint(std::string_view s, unsigned long long &out);

/// Split a CSV line on commas (no quoting: the formats read here have none). Strips a
/// trailing carriage return. The views point into @p line.
void split_csv(std::string_view line, std::vector<std::string_view> &fields);

} // namespace lodestone::io
