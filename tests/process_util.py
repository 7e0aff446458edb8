"""process_util.py: what the Python tests share about the processes they
start (standard library only)."""
import signal
import subprocess


def stop_process(proc, log):
    """SIGTERM, then SIGKILL after 30 s; closes the process's log file and
    returns its exit status (non-zero on a sanitizer's report)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    log.close()
    return proc.returncode
