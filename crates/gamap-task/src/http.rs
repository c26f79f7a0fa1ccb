//! The HTTP client every outside request goes through (LLM servers, model downloads): reqwest's
//! blocking client on rustls with the *ring* crypto provider.
//!
//! Why ring: reqwest's `rustls` feature brings rustls' default provider, aws-lc-rs, whose C
//! library (aws-lc-sys, with its own CMake-free build of AWS-LC) was the single largest unit of
//! gamap's cold build (103 s of 2,700 CPU-seconds, measured with `cargo build --timings`); ring
//! compiles in a fraction of that and serves TLS 1.2/1.3 to the same servers, without the
//! post-quantum key exchange aws-lc-rs adds. The certificates are still checked by the
//! platform's verifier (`rustls-platform-verifier`).

/// A blocking client builder with TLS ready (the process-wide rustls provider is installed on
/// first use; a provider installed earlier by someone else is kept).
pub fn client_builder() -> reqwest::blocking::ClientBuilder {
    // rustls 0.23.48 deprecates ring's provider for its lack of post-quantum key exchange
    // (X25519MLKEM768); classical TLS 1.3 key exchange, which every LLM and model server speaks,
    // is what it offers. Err only means a provider is already installed, which serves as well.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    reqwest::blocking::Client::builder()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tls_is_ready_and_a_server_that_does_not_speak_it_is_an_error_not_a_panic() {
        let client = client_builder()
            .timeout(std::time::Duration::from_secs(5))
            .build()
            .expect("a client builds with the ring provider");
        // A plain TCP server that answers garbage to the TLS handshake.
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let server = std::thread::spawn(move || {
            if let Ok((mut stream, _)) = listener.accept() {
                use std::io::Write;
                stream.write_all(b"HTTP/1.1 200 OK\r\n\r\nnot tls").ok();
            }
        });
        let err = client
            .get(format!("https://127.0.0.1:{port}/"))
            .send()
            .expect_err("a TLS handshake with a plain HTTP server fails");
        assert!(err.is_connect() || err.is_request(), "{err:?}");
        server.join().unwrap();
    }
}
