// SPDX-License-Identifier: BSD-3-Clause
//
// Command-line options of the `lodestone` subcommands: "--name value" and "--flag", declared
// up front so a typo is an error ("unknown option --partciles") rather than silently ignored.
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace lodestone::cli
{

class UsageError : public std::runtime_error
{
      public:
	using std::runtime_error::runtime_error;
};

/// `--help` (or `-h`) anywhere among the options: the command's usage, for stdout, exit 0.
class HelpRequested : public std::runtime_error
{
      public:
	using std::runtime_error::runtime_error;
};

struct OptionSpec {
	const char *name; // without the leading dashes
	bool takes_value;
	bool repeatable = false;
};

class Args
{
      public:
	/// Parse argv[first..argc). @throws UsageError, HelpRequested (with the usage text)
	Args(const std::string &command, int argc, char **argv, int first,
	     const std::vector<OptionSpec> &spec);

	bool has(const std::string &name) const
	{
		return values_.count(name) > 0;
	}
	/// The value of a required option. @throws UsageError when missing
	const std::string &required(const std::string &name) const;
	std::string get(const std::string &name, const std::string &dflt) const;
	std::vector<std::string> all(const std::string &name) const;
	double number(const std::string &name, double dflt) const;
	long long integer(const std::string &name, long long dflt, long long min,
			  long long max) const;
	/// Value restricted to a set of choices.
	std::string choice(const std::string &name, const std::vector<std::string> &choices,
			   const std::string &dflt) const;
	const std::string &command() const
	{
		return command_;
	}

      private:
	std::string command_;
	std::multimap<std::string, std::string> values_;
};

} // namespace lodestone::cli
