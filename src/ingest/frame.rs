//! Line framing of a byte stream (pure): bytes in as they arrive, complete NDJSON
//! lines out, with the line length capped so that a sensor that never sends a
//! newline costs a bounded buffer, one `too_long` count, and nothing else.

/// A line longer than the cap; its bytes are skipped up to the next newline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineTooLong {
    /// Bytes seen of the line when it was given up (at least the cap plus one).
    pub len: usize,
}

/// Splits a stream into lines of at most `max_line_bytes` (without `\n` or a
/// trailing `\r`); blank lines are skipped.
#[derive(Debug)]
pub struct LineFramer {
    buf: Vec<u8>,
    start: usize,
    /// Inside a too-long line: drop bytes up to the next newline.
    discarding: bool,
    max_line_bytes: usize,
}

impl LineFramer {
    #[must_use]
    pub fn new(max_line_bytes: usize) -> Self {
        Self {
            buf: Vec::with_capacity(2 * max_line_bytes),
            start: 0,
            discarding: false,
            max_line_bytes,
        }
    }

    /// Appends bytes read from the stream.
    pub fn extend(&mut self, mut data: &[u8]) {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        if self.discarding {
            match data.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    self.discarding = false;
                    data = &data[i + 1..];
                }
                None => return,
            }
        }
        self.buf.extend_from_slice(data);
    }

    /// The next complete line, if one has arrived.
    pub fn next_line(&mut self) -> Option<Result<&[u8], LineTooLong>> {
        loop {
            let rest = &self.buf[self.start..];
            let Some(i) = rest.iter().position(|&b| b == b'\n') else {
                if rest.len() > self.max_line_bytes {
                    let len = rest.len();
                    self.buf.clear();
                    self.start = 0;
                    self.discarding = true;
                    return Some(Err(LineTooLong { len }));
                }
                return None;
            };
            let (s, mut e) = (self.start, self.start + i);
            self.start = e + 1;
            if e > s && self.buf[e - 1] == b'\r' {
                e -= 1;
            }
            if self.buf[s..e].iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            if e - s > self.max_line_bytes {
                return Some(Err(LineTooLong { len: e - s }));
            }
            return Some(Ok(&self.buf[s..e]));
        }
    }

    /// At the end of the stream: the last line if it had no newline.
    pub fn finish(&mut self) -> Option<Result<&[u8], LineTooLong>> {
        if self.discarding {
            return None;
        }
        let s = self.start;
        let mut e = self.buf.len();
        self.start = e;
        if e > s && self.buf[e - 1] == b'\r' {
            e -= 1;
        }
        if self.buf[s..e].iter().all(u8::is_ascii_whitespace) {
            return None;
        }
        if e - s > self.max_line_bytes {
            return Some(Err(LineTooLong { len: e - s }));
        }
        Some(Ok(&self.buf[s..e]))
    }

    /// Bytes buffered (bounded by the cap plus one read).
    #[must_use]
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(f: &mut LineFramer) -> Vec<Result<Vec<u8>, LineTooLong>> {
        let mut out = Vec::new();
        while let Some(item) = f.next_line() {
            out.push(item.map(<[u8]>::to_vec));
        }
        out
    }

    #[test]
    fn lines_split_across_reads_are_joined() {
        let mut f = LineFramer::new(64);
        f.extend(b"ab");
        assert!(collect(&mut f).is_empty());
        f.extend(b"c\r\n\n  \nde");
        assert_eq!(collect(&mut f), vec![Ok(b"abc".to_vec())]);
        f.extend(b"f\n");
        assert_eq!(collect(&mut f), vec![Ok(b"def".to_vec())]);
        assert_eq!(f.buffered(), 0);
    }

    #[test]
    fn a_line_without_newline_beyond_the_cap_is_skipped_to_the_next_newline() {
        let mut f = LineFramer::new(8);
        f.extend(b"0123456789");
        assert_eq!(collect(&mut f), vec![Err(LineTooLong { len: 10 })]);
        f.extend(b"more junk");
        assert!(collect(&mut f).is_empty());
        assert_eq!(f.buffered(), 0, "the junk is not kept");
        f.extend(b"tail\nok\n");
        assert_eq!(collect(&mut f), vec![Ok(b"ok".to_vec())]);
    }

    #[test]
    fn a_complete_line_over_the_cap_is_rejected_and_the_next_is_kept() {
        let mut f = LineFramer::new(4);
        f.extend(b"12345\nabc\n");
        assert_eq!(
            collect(&mut f),
            vec![Err(LineTooLong { len: 5 }), Ok(b"abc".to_vec())]
        );
    }

    #[test]
    fn the_last_line_without_newline_is_returned_at_the_end() {
        let mut f = LineFramer::new(64);
        f.extend(b"a\nlast");
        assert_eq!(collect(&mut f), vec![Ok(b"a".to_vec())]);
        assert_eq!(
            f.finish().map(|r| r.map(<[u8]>::to_vec)),
            Some(Ok(b"last".to_vec()))
        );
    }
}
