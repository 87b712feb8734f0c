//! Shared bearer-token authentication between roam's pods: a tonic interceptor for
//! servers ([`ServerAuth`]) that checks `authorization: Bearer <token>` in constant
//! time, its client half ([`ClientAuth`]) that adds the header, and the token source
//! (`ROAM_TOKEN`, or a file named by `ROAM_TOKEN_FILE`, e.g. a mounted Kubernetes
//! Secret). The metrics server of [`crate::server`] uses the same check for
//! `/metrics` and `/status` (never `/healthz`, which probes call without a token).
//!
//! Wrap only roam's own services (`InferenceServer::with_interceptor(svc, auth)`);
//! leave `grpc.health.v1.Health` unwrapped so kubelet `grpc` probes keep working.
//! The token is a shared secret, not TLS: it keeps stray clients out of a cluster
//! network, it does not encrypt traffic ([`crate::tls`] does). A token file open to
//! others is refused ([`AuthError::OpenPermissions`]).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tonic::metadata::{AsciiMetadataValue, MetadataValue};
use tonic::service::Interceptor;
use tonic::{Request, Status};

use crate::metrics::RejectedMessages;

/// Environment variable holding the token itself.
pub const TOKEN_ENV: &str = "ROAM_TOKEN";
/// Environment variable naming a file that holds the token (trailing whitespace
/// ignored); used when `ROAM_TOKEN` is unset.
pub const TOKEN_FILE_ENV: &str = "ROAM_TOKEN_FILE";

#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    #[error("{origin}: the token is empty")]
    Empty { origin: String },
    #[error("{origin}: the token must be visible ASCII without spaces (1..=4096 bytes)")]
    Invalid { origin: String },
    #[error("reading the token file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(
        "the token file {path} has mode {mode:04o}: others may read or change it (or its group change it); \
         restrict it, e.g. chmod 600 {path} (a Kubernetes Secret: defaultMode 0400 or 0440)",
        path = path.display()
    )]
    OpenPermissions { path: PathBuf, mode: u32 },
}

/// Refuses a token file that others can read or write, or its group write; warns when
/// its group can read it (a Kubernetes Secret mounted with `fsGroup` is 0440).
fn check_mode(path: &Path) -> Result<(), AuthError> {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(path).map_err(|source| AuthError::Io { path: path.to_owned(), source })?;
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o027 != 0 {
        return Err(AuthError::OpenPermissions { path: path.to_owned(), mode });
    }
    if mode & 0o040 != 0 {
        tracing::warn!(
            "the token file {} has mode {mode:04o}: its group can read it (chmod 600 to keep it to its owner)",
            path.display()
        );
    }
    Ok(())
}

/// A shared secret. `Debug` never prints it.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(Arc<str>);

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Token(<{} bytes redacted>)", self.0.len())
    }
}

impl Token {
    /// A token from its text; `origin` names where it came from for errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, AuthError> {
        let text = text.trim();
        if text.is_empty() {
            return Err(AuthError::Empty { origin: origin.to_owned() });
        }
        if text.len() > 4096 || !text.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(AuthError::Invalid { origin: origin.to_owned() });
        }
        Ok(Self(text.into()))
    }

    /// The token in `path`, which must not be open to others ([`AuthError::OpenPermissions`]).
    pub fn from_file(path: &Path) -> Result<Self, AuthError> {
        check_mode(path)?;
        let text = std::fs::read_to_string(path)
            .map_err(|source| AuthError::Io { path: path.to_owned(), source })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// `ROAM_TOKEN`, else the file named by `ROAM_TOKEN_FILE`, else `None`
    /// (authentication off).
    pub fn from_env() -> Result<Option<Self>, AuthError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// [`Token::from_env`] over an arbitrary variable lookup (testable without
    /// touching the process environment).
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, AuthError> {
        Self::from_vars(TOKEN_ENV, TOKEN_FILE_ENV, lookup)
    }

    /// The variable `token_var`, else the file named by the variable `file_var`, else
    /// `None`; an empty name is not looked up.
    pub fn from_vars(
        token_var: &str,
        file_var: &str,
        lookup: impl Fn(&str) -> Option<String>,
    ) -> Result<Option<Self>, AuthError> {
        let var = |name: &str| if name.is_empty() { None } else { lookup(name) };
        if let Some(text) = var(token_var) {
            return Self::parse(&text, &format!("${token_var}")).map(Some);
        }
        match var(file_var) {
            Some(path) => Self::from_file(Path::new(&path)).map(Some),
            None => Ok(None),
        }
    }

    /// The `authorization` header value a client sends.
    pub fn bearer_header(&self) -> String {
        format!("Bearer {}", self.0)
    }

    /// Whether an `authorization` header value carries this token. The scheme is
    /// case-insensitive (RFC 6750); the token compares in constant time.
    pub fn check_header(&self, header: &[u8]) -> bool {
        const SCHEME: &[u8] = b"bearer ";
        if header.len() < SCHEME.len() || !header[..SCHEME.len()].eq_ignore_ascii_case(SCHEME) {
            return false;
        }
        let presented = header[SCHEME.len()..].trim_ascii();
        constant_time_eq(presented, self.0.as_bytes())
    }
}

/// Byte equality whose running time depends only on the lengths, not on where the
/// inputs differ (so a remote caller cannot find the token byte by byte by timing):
/// `subtle`'s `ConstantTimeEq`, whose result the optimiser cannot branch on early.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    use subtle::ConstantTimeEq;
    // `ct_eq` of slices of different lengths is false at once; the length of a
    // token is not the secret.
    bool::from(a.ct_eq(b))
}

/// Server-side tonic interceptor: rejects calls without the right bearer token with
/// `UNAUTHENTICATED`, counting them as `roam_rejected_messages_total{reason="unauthenticated"}`
/// when given the role's counter.
#[derive(Clone, Debug)]
pub struct ServerAuth {
    token: Token,
    rejected: Option<RejectedMessages>,
}

impl ServerAuth {
    pub fn new(token: Token) -> Self {
        Self { token, rejected: None }
    }

    pub fn with_rejected(mut self, rejected: RejectedMessages) -> Self {
        self.rejected = Some(rejected);
        self
    }
}

impl Interceptor for ServerAuth {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let ok =
            request.metadata().get("authorization").is_some_and(|v| self.token.check_header(v.as_bytes()));
        if ok {
            Ok(request)
        } else {
            if let Some(rejected) = &self.rejected {
                rejected.inc("unauthenticated");
            }
            Err(Status::unauthenticated("missing or wrong bearer token"))
        }
    }
}

/// Client-side tonic interceptor: adds `authorization: Bearer <token>` to every call
/// (`InferenceClient::with_interceptor(channel, ClientAuth::new(&token))`).
#[derive(Clone, Debug)]
pub struct ClientAuth {
    header: AsciiMetadataValue,
}

impl ClientAuth {
    pub fn new(token: &Token) -> Self {
        // `Token::parse` admits only visible ASCII, always a valid header value.
        let header = MetadataValue::try_from(token.bearer_header()).expect("token is visible ASCII");
        Self { header }
    }
}

impl Interceptor for ClientAuth {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        request.metadata_mut().insert("authorization", self.header.clone());
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn token() -> Token {
        Token::parse("s3cr3t-Token_value", "test").unwrap()
    }

    #[test]
    fn parse_rejects_empty_and_odd_tokens_naming_the_origin() {
        let e = Token::parse("  \n", "ROAM_TOKEN").unwrap_err();
        assert!(e.to_string().contains("ROAM_TOKEN") && e.to_string().contains("empty"), "{e}");
        assert!(matches!(Token::parse("with space", "x"), Err(AuthError::Invalid { .. })));
        assert!(matches!(Token::parse("tab\there", "x"), Err(AuthError::Invalid { .. })));
        assert!(matches!(Token::parse("é", "x"), Err(AuthError::Invalid { .. })));
        assert_eq!(Token::parse(" abc\n", "x").unwrap(), Token::parse("abc", "y").unwrap());
        assert!(!format!("{:?}", token()).contains("s3cr3t"));
    }

    #[test]
    fn env_then_file_then_none() {
        let tmp = roam_tests::tempdir("auth");
        let dir = tmp.path();
        let file = dir.join("token");
        std::fs::write(&file, "from-file\n").unwrap();
        std::fs::set_permissions(&file, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
        let file_s = file.display().to_string();
        let t = Token::from_lookup(|k| (k == TOKEN_FILE_ENV).then(|| file_s.clone())).unwrap().unwrap();
        assert!(t.check_header(b"Bearer from-file"));
        let t = Token::from_lookup(|k| match k {
            TOKEN_ENV => Some("from-env".into()),
            _ => Some(file_s.clone()),
        })
        .unwrap()
        .unwrap();
        assert!(t.check_header(b"Bearer from-env"));
        assert!(Token::from_lookup(|_| None).unwrap().is_none());
        let missing = dir.join("missing");
        let m = missing.display().to_string();
        let e = Token::from_lookup(|k| (k == TOKEN_FILE_ENV).then(|| m.clone())).unwrap_err();
        assert!(e.to_string().contains("missing"), "{e}");
    }

    #[test]
    fn token_files_open_to_others_are_refused_naming_file_and_mode() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = roam_tests::tempdir("auth-mode");
        let file = tmp.path().join("token");
        std::fs::write(&file, "s3cr3t\n").unwrap();
        for mode in [0o604, 0o644, 0o620, 0o666, 0o602] {
            std::fs::set_permissions(&file, std::fs::Permissions::from_mode(mode)).unwrap();
            let e = Token::from_file(&file).unwrap_err().to_string();
            assert!(e.contains(&file.display().to_string()), "{e}");
            assert!(e.contains(&format!("{mode:04o}")) && e.contains("chmod 600"), "{e}");
        }
        for mode in [0o600, 0o400, 0o440, 0o640] {
            std::fs::set_permissions(&file, std::fs::Permissions::from_mode(mode)).unwrap();
            assert!(Token::from_file(&file).unwrap().check_header(b"Bearer s3cr3t"), "{mode:o}");
        }
    }

    #[test]
    fn header_check() {
        let t = token();
        assert!(t.check_header(b"Bearer s3cr3t-Token_value"));
        assert!(t.check_header(b"bearer  s3cr3t-Token_value "));
        assert!(!t.check_header(b"Bearer s3cr3t-Token_valuX"));
        assert!(!t.check_header(b"Bearer s3cr3t-Token_valu"));
        assert!(!t.check_header(b"Basic s3cr3t-Token_value"));
        assert!(!t.check_header(b"s3cr3t-Token_value"));
        assert!(!t.check_header(b""));
        assert!(constant_time_eq(b"", b""));
        assert!(!constant_time_eq(b"a", b"b"));
    }

    #[test]
    fn interceptors_round_trip_and_count_rejections() {
        let t = token();
        let mut reg = prometheus_client::registry::Registry::default();
        let learner = crate::LearnerMetrics::register(&mut reg);
        let mut server = ServerAuth::new(t.clone()).with_rejected(learner.rejected.clone());
        let mut client = ClientAuth::new(&t);

        let req = client.call(Request::new(())).unwrap();
        assert!(server.call(req).is_ok());

        let status = server.call(Request::new(())).unwrap_err();
        assert_eq!(status.code(), tonic::Code::Unauthenticated);
        let other = Token::parse("other", "x").unwrap();
        let req = ClientAuth::new(&other).call(Request::new(())).unwrap();
        assert_eq!(server.call(req).unwrap_err().code(), tonic::Code::Unauthenticated);
        assert_eq!(learner.rejected.get("unauthenticated"), 2);
    }
}
