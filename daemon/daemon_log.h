/* daemon_log.h: converged's log line, "converged: ..." on stderr (the
 * systemd journal), one call one line. */
#ifndef CV_DAEMON_LOG_H
#define CV_DAEMON_LOG_H

void cv__daemon_log(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

#endif
